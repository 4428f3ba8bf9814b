//! The optimiser's text report (`Display` of [`OptimizeRun`]): the run, its scenarios and
//! window, the validated front with spreads, the knee, the pick and the recommendation.

use std::fmt;

use super::objective::Status;
use super::run::{OptimizeRun, Rule};
use crate::fmt::{Exact, fmt_num};
use crate::problem::{QpModel, SearchPhase};

fn seeds_text(s: &[u64]) -> String {
    if s.len() > 2 && s.windows(2).all(|w| w[1] == w[0].wrapping_add(1)) {
        format!("{}..={}", s[0], s[s.len() - 1])
    } else {
        format!("{s:?}")
    }
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}

impl fmt::Display for OptimizeRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let u = &self.time_unit;
        let h = self.h;
        let oc = &self.optimizer;
        let v = &self.validation;
        let a = &self.accounting;
        writeln!(
            f,
            "optimize {} ({}): {} evaluations on {} training scenario(s), validated on {} in {:.2} s{}",
            self.loop_name,
            self.problem,
            a.search_evaluations,
            self.training.len(),
            v.scenarios.len(),
            self.seconds,
            if self.search.timed_out {
                " (search stopped by the time limit)"
            } else {
                ""
            }
        )?;
        writeln!(
            f,
            "box: a in [{}, {}] %, tau in [{}, {}], hk in [{}, {}] samples (h = {} {u}){}{}",
            fmt_num(oc.a_min),
            fmt_num(oc.a_max),
            oc.tau_min,
            oc.tau_max,
            oc.hk_min,
            oc.hk_max,
            Exact(h),
            oc.max_energy
                .map_or(String::new(), |e| format!(", a·tau <= {}", Exact(e))),
            oc.max_reversals_per_hour
                .map_or(String::new(), |e| format!(", reversals <= {}/h", Exact(e)))
        )?;
        if oc.phases.len() < SearchPhase::ALL.len() {
            let names = |on: bool| {
                SearchPhase::ALL
                    .into_iter()
                    .filter(|p| oc.runs(*p) == on)
                    .map(|p| p.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            // Round phases give their budget to the others; `fit` spends none.
            let mut why = Vec::new();
            if SearchPhase::ALL
                .into_iter()
                .any(|p| p != SearchPhase::Fit && !oc.runs(p))
            {
                why.push("their budget went to the others");
            }
            if !oc.runs(SearchPhase::Fit) {
                why.push("without fit the gp surrogates kept their starting hyperparameters");
            }
            writeln!(
                f,
                "search phases: {} (switched off: {}; {})",
                if oc.phases.is_empty() {
                    "none but the initial design and space-filling points".to_string()
                } else {
                    names(true)
                },
                names(false),
                why.join("; ")
            )?;
        }
        if oc.qp_model != QpModel::default() {
            writeln!(
                f,
                "qp phase's steps from: {} (qp_model; default {})",
                oc.qp_model.name(),
                QpModel::default().name()
            )?;
        }
        writeln!(
            f,
            "seeds: training {} (the search sees only these), validation {} (every figure below marked 'val' comes from these)",
            seeds_text(&oc.seeds),
            seeds_text(&oc.validation_seeds)
        )?;
        let w = &self.window;
        let (tp0, tp1) = range(self.training.iter().map(|s| s.periods));
        let (vp0, vp1) = range(v.scenarios.iter().map(|s| s.periods));
        writeln!(
            f,
            "scored window: {} samples ({:.3} h){}; knocker-off limit-cycle periods per scenario: training {}-{}, validation {}-{} (reversal events twice that)",
            w.samples,
            w.hours,
            if w.lengthened {
                format!(
                    ", lengthened from the problem's {} samples ({:.3} h, {} periods) to hold {} periods",
                    w.problem_samples,
                    w.problem_hours,
                    fmt_num(w.problem_periods),
                    fmt_num(w.min_periods)
                )
            } else {
                String::new()
            },
            fmt_num(tp0),
            fmt_num(tp1),
            fmt_num(vp0),
            fmt_num(vp1)
        )?;
        writeln!(
            f,
            "rollouts: search {} ({} evaluations x {} scenarios), validation {} ({} settings x {} scenarios), knocker-off {}",
            a.search_rollouts,
            a.search_evaluations,
            self.training.len(),
            a.validation_rollouts,
            a.validated_settings,
            v.scenarios.len(),
            a.baseline_rollouts
        )?;
        for x in &self.warnings {
            writeln!(f, "warning: {x}")?;
        }
        let nc = v.candidates.iter().filter(|c| !c.confirmed).count();
        let tf = v.candidates.iter().filter(|c| c.training_front).count();
        let tf_conf = v
            .candidates
            .iter()
            .filter(|c| c.training_front && c.confirmed)
            .count();
        let within = v
            .candidates
            .iter()
            .filter(|c| c.confirmed && c.note.is_some())
            .count();
        writeln!(
            f,
            "front: {} of {} training-front settings confirmed on validation; validated front {} settings ({} validated, {} not confirmed; {} of the front dominated on validation means but within {} standard errors of the noise); hypervolume on a log ISE scale (ln ISE ratio up to ln {}, reversals/h up to {}, energy up to {}): training {:.6e}, validation {:.6e} (linear ISE scale: {:.6e}, {:.6e})",
            tf_conf,
            tf,
            v.front.len(),
            v.candidates.len(),
            nc,
            within,
            fmt_num(v.dominance_z),
            fmt_num(self.search.reference[0]),
            fmt_num(self.search.reference[1]),
            fmt_num(self.search.reference[2]),
            self.search.log_hypervolume,
            v.log_hypervolume,
            self.search.hypervolume,
            v.hypervolume,
        )?;
        if let Some(rf) = &self.reference_front {
            writeln!(
                f,
                "reference enumeration (every (tau, hk) pair x {} amplitudes on the training scenarios: {} evaluations, front {} settings): log-ISE hypervolume {:.6e}; the training front is {:.2} % below it",
                rf.amplitudes, rf.evaluations, rf.front, rf.log_hypervolume, rf.gap_percent
            )?;
        }
        let infeasible = self
            .search
            .evaluations
            .iter()
            .filter(|e| e.status != Status::Ok)
            .count();
        if infeasible > 0 {
            writeln!(
                f,
                "{infeasible} evaluation(s) infeasible in training (diverged, saturated or over the wear limit): see evaluations.csv"
            )?;
        }
        let ms = self.marks();
        writeln!(
            f,
            "\n{:<5} {:>9} {:>24} {:>9} {:>20} {:>10} {:>9} {:>9} {:>7} {:>7}  marks",
            "",
            "train ISE",
            "val ISE ratio [p10-p90]",
            "train r/h",
            "val rev/h [p10-p90]",
            "val trav/h",
            "a·tau",
            "a %",
            "tau",
            "hk"
        )?;
        let row = |f: &mut fmt::Formatter<'_>, k: usize, tag: &str| -> fmt::Result {
            let c = self.candidate(k);
            let x = &c.validation;
            let labels: Vec<&str> = ms
                .iter()
                .filter(|(i, _)| *i == k)
                .map(|(_, l)| l.as_str())
                .collect();
            let val_ise = if x.status == Status::Ok || x.ise_ratio.mean != f64::MAX {
                format!(
                    "{:.4} [{:.4}-{:.4}]",
                    x.ise_ratio.mean, x.ise_ratio.p10, x.ise_ratio.p90
                )
            } else {
                "-".into()
            };
            let val_rev = if x.reversals_per_hour.mean != f64::MAX {
                format!(
                    "{:.0} [{:.0}-{:.0}]",
                    x.reversals_per_hour.mean, x.reversals_per_hour.p10, x.reversals_per_hour.p90
                )
            } else {
                "-".into()
            };
            writeln!(
                f,
                "{:<5} {:>9.4} {:>24} {:>9.1} {:>20} {:>10.1} {:>9.4} {:>9.4} {:>7} {:>7}  {}",
                tag,
                c.training.ise_ratio,
                val_ise,
                c.training.reversals_per_hour,
                val_rev,
                x.travel_per_hour.mean,
                x.energy,
                c.setting.a,
                format!("{}{u}", fmt_num(c.setting.tau as f64 * h)),
                format!("{}{u}", fmt_num(c.setting.hk as f64 * h)),
                labels.join(", ")
            )
        };
        let limit = if self.full { usize::MAX } else { 25 };
        let n = v.front.len();
        let shown: Vec<usize> = if n <= limit {
            v.front.clone()
        } else {
            let mut s: Vec<usize> = (0..limit)
                .map(|k| v.front[k * (n - 1) / (limit - 1)])
                .collect();
            for (i, _) in &ms {
                if v.front.contains(i) && !s.contains(i) {
                    s.push(*i);
                }
            }
            s.sort_by(|a, b| {
                v.candidates[*a]
                    .validation
                    .ise_ratio
                    .mean
                    .total_cmp(&v.candidates[*b].validation.ise_ratio.mean)
            });
            s
        };
        for &k in &shown {
            row(f, k, "front")?;
        }
        if shown.len() < n {
            writeln!(
                f,
                "... {} of {} validated front members shown (all with OptimizeRun::full, --full on the command line; front.csv has every one)",
                shown.len(),
                n
            )?;
        }
        for (i, l) in &ms {
            if !v.front.contains(i) {
                row(f, *i, "n.c.")?;
                writeln!(
                    f,
                    "      ^ {l} is not confirmed: {}",
                    self.candidate(*i).note.as_deref().unwrap_or("")
                )?;
            }
        }
        writeln!(
            f,
            "{:<5} {:>9.4} {:>24} {:>9.1} {:>20} {:>10} {:>9} {:>9} {:>7} {:>7}  knocker off",
            "off",
            1.0,
            "1",
            self.search.baseline_reversals_per_hour,
            format!("{:.0}", v.baseline_reversals_per_hour),
            "-",
            0,
            "-",
            "-",
            "-"
        )?;
        if nc > 0 {
            writeln!(
                f,
                "{nc} validated setting(s) not confirmed (dominated on the validation scenarios): in front.csv as 'not confirmed'"
            )?;
        }
        writeln!(f)?;
        let line = |f: &mut fmt::Formatter<'_>, label: &str, k: usize| -> fmt::Result {
            let x = self.candidate(k);
            let fig = self.reported(k);
            write!(
                f,
                "{label}: a = {:.4}%, tau = {} samples ({} {u}), hk = {} samples ({} {u}): on {} hold-out seeds ISE ratio {:.4} (90% interval {:.4}-{:.4}; per seed p10-p90 {:.4}-{:.4}), {:.0} reversals/h (p10-p90 {:.0}-{:.0}); validation {:.4}, {:.0}/h; training {:.4}, {:.0}/h",
                x.setting.a,
                x.setting.tau,
                fmt_num(x.setting.tau as f64 * h),
                x.setting.hk,
                fmt_num(x.setting.hk as f64 * h),
                v.holdout_seeds.len(),
                fig.ise_ratio.mean,
                fig.ise_ratio.ci90[0],
                fig.ise_ratio.ci90[1],
                fig.ise_ratio.p10,
                fig.ise_ratio.p90,
                fig.reversals_per_hour.mean,
                fig.reversals_per_hour.p10,
                fig.reversals_per_hour.p90,
                x.validation.ise_ratio.mean,
                x.validation.reversals_per_hour.mean,
                x.training.ise_ratio,
                x.training.reversals_per_hour,
            )
        };
        // What the reported figures average over: the setting at each band scenario.
        let by_band = |f: &mut fmt::Formatter<'_>, k: usize| -> fmt::Result {
            let fig = self.reported(k);
            if fig.by_variant.is_empty() {
                return Ok(());
            }
            let parts: Vec<String> = fig
                .by_variant
                .iter()
                .map(|b| {
                    format!(
                        "band x{}{}: {:.4} at {:.0}/h",
                        fmt_num(b.band_scale),
                        if b.asymmetric { " asymmetric" } else { "" },
                        b.ise_ratio,
                        b.reversals_per_hour
                    )
                })
                .collect();
            writeln!(
                f,
                "  by band scenario, same seeds (the figures above pool them): {}",
                parts.join("; ")
            )
        };
        let c = &self.costs;
        match self.pick {
            Some(k) => {
                line(f, "cost-weighted pick", k)?;
                if c.max_reversals_per_hour.is_none() {
                    write!(
                        f,
                        "; cost {}/h{} (knocker off {}/h)",
                        fmt_num(self.hourly_cost(k)),
                        if c.worst_band && !self.reported(k).by_variant.is_empty() {
                            " at its costliest band scenario"
                        } else {
                            ""
                        },
                        fmt_num(c.hourly(v.baseline_reversals_per_hour, 1.0))
                    )?;
                }
                writeln!(f)?;
                by_band(f, k)?;
            }
            None => match self.rule {
                Rule::CostWeightedPick if let Some(budget) = c.max_reversals_per_hour => {
                    let fewest = v
                        .front
                        .iter()
                        .map(|&k| self.candidate(k).validation.reversals_per_hour.mean)
                        .fold(f64::INFINITY, f64::min);
                    writeln!(
                        f,
                        "cost-weighted pick: no knocker (no validated front setting stays within the reversal budget of {}/h; the fewest on the front: {}/h on validation; the knocker-off loop: {:.0}/h)",
                        Exact(budget),
                        if fewest.is_finite() {
                            format!("{fewest:.0}")
                        } else {
                            "none (an empty front)".into()
                        },
                        v.baseline_reversals_per_hour
                    )?
                }
                Rule::CostWeightedPick => writeln!(
                    f,
                    "cost-weighted pick: no knocker (every validated front setting costs more than it saves under the given costs)"
                )?,
                Rule::Knee => writeln!(
                    f,
                    "cost-weighted pick: not made (no value of quality and no reversal budget given{}{})",
                    if c.per_1000_reversals > 0.0 {
                        "; a wear cost alone has nothing to weigh against"
                    } else {
                        ""
                    },
                    if c.worst_band {
                        "; worst_band, which judges the pick, has no effect"
                    } else {
                        ""
                    }
                )?,
            },
        }
        if let Some(k) = v.knee {
            line(f, "knee", k)?;
            writeln!(f)?;
            by_band(f, k)?;
        }
        writeln!(
            f,
            "({} chosen on the validation seeds and reported on hold-out seeds {} that neither the search nor the choice saw)",
            if self.pick.is_some() {
                "knee and pick are"
            } else {
                "the knee is"
            },
            seeds_text(&v.holdout_seeds)
        )?;
        match self.rule {
            Rule::CostWeightedPick => writeln!(
                f,
                "recommended: the cost-weighted pick{}",
                match (c.worst_band, !self.banded()) {
                    (false, _) => "",
                    (true, false) => " (each setting judged at its costliest band scenario)",
                    (true, true) =>
                        " (worst_band has no effect here: the scenarios hold one band; give band_scale, e.g. --band-scale 0.8,1,1.2)",
                }
            )?,
            Rule::Knee => writeln!(
                f,
                "recommended: the knee (no value of quality given: Costs::variability_per_hour or max_reversals_per_hour, --variability-cost or --reversal-budget on the command line; give it to trade quality against wear)"
            )?,
        }
        Ok(())
    }
}

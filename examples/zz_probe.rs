use knockopt::estimate::data::LoopData;
use knockopt::estimate::hammerstein::{FitData, StemModel, estimate_with, starts};
use knockopt::estimate::oscillation;
use knockopt::problem::{ProblemFile, RawNoise, RawValve};
use knockopt::sim::{Exogenous, Trace, rollout};
use std::path::Path;
fn main() {
    for (d, nx) in [(1.0, 2.0), (2.0, 1.0), (6.0, 1.0), (4.0, 1.0)] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("problems")
            .join("third-order.toml");
        let mut raw = ProblemFile::read(&p).unwrap();
        raw.knocker = None;
        raw.valve = RawValve::OneParameter { d };
        let n = raw.noise.clone().unwrap_or_default();
        raw.noise = Some(RawNoise {
            std: n.std * nx,
            seed: n.seed + (d as u64) * 7,
        });
        let cfg = raw.check(&p).unwrap();
        let mut tr = Trace::for_config(&cfg);
        rollout(&cfg, &Exogenous::new(&cfg, cfg.seed), None, &mut tr).unwrap();
        let nn = tr.t.len();
        let data = LoopData::from_trace(&tr, cfg.timing.h, true).slice(nn / 4, nn);
        let eo = oscillation::detect(&data.error(), data.ts);
        let fd = FitData::new(&data.op, &data.pv, Some(eo.period / data.ts));
        let mut m = estimate_with(&fd);
        let lm = m.model.clone().unwrap();
        let (na, nb, nk) = (lm.a.len(), lm.b.len(), lm.nk);
        m.sharpen(&fd);
        let sb = m.sharp.clone().unwrap();
        // truth with many starts, same orders
        let mut best = (f64::INFINITY, 0.0, 0.0);
        for k in 0..41 {
            let dd = d * (0.98 + 0.001 * k as f64);
            let (mse, x0) = fd.best_start(
                starts(data.op[0], dd, 201),
                data.op[0],
                Some((na, nb, nk)),
                |x0| StemModel::eq1(dd, x0),
            );
            if mse < best.0 {
                best = (mse, dd, x0);
            }
        }
        for delta in [
            -0.003, -0.001, -0.0003, -0.0001, 0.0, 0.0001, 0.0003, 0.001, 0.003,
        ] {
            let dd = d * (1.0 + delta);
            let (m201, _) = fd.best_start(
                starts(data.op[0], dd, 201),
                data.op[0],
                Some((na, nb, nk)),
                |x0| StemModel::eq1(dd, x0),
            );
            let (m17, _) = fd.best_start(
                starts(data.op[0], dd, 17),
                data.op[0],
                Some((na, nb, nk)),
                |x0| StemModel::eq1(dd, x0),
            );
            print!(" [{delta}: {:.4}/{:.4}]", m201 / sb.median, m17 / sb.median);
        }
        println!();
        println!(
            "d {d} x{nx}: span {:.3} step {:.4} q {} orders {:?}; grid d {:.3} mse {:.5}; scan d {:.3} scan_mse {:.5} median {:.5} sharp {}; truth-near best d {:.4} mse {:.5} (ratio to median {:.3})",
            fd.span,
            fd.span * 0.95 / 2000.0,
            fd.q,
            (na, nb, nk),
            m.d,
            m.mse,
            sb.d,
            sb.scan_mse,
            sb.median,
            sb.sharp,
            best.1,
            best.0,
            best.0 / sb.median
        );
    }
}

//! Print oscillation statistics of the ISDB loops (development aid).
use knockopt::estimate::data::{LoadOptions, load};
use knockopt::estimate::oscillation::detect;
use std::path::Path;
fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real-loops/isdb");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    for p in names {
        let d = load(&p, &LoadOptions::default()).unwrap();
        let e = detect(&d.error(), d.ts);
        let o = detect(&d.op, d.ts);
        println!(
            "{:?}: n {} err cycles {} r {:.2} period {:.1} | op cycles {} r {:.2} period {:.1}",
            p.file_name().unwrap(),
            d.pv.len(),
            e.cycles,
            e.regularity,
            e.period,
            o.cycles,
            o.regularity,
            o.period
        );
    }
}

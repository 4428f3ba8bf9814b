//! The paper's reference numbers (Srinivasan & Rengaswamy 2005), as named data: each row
//! is a knocker setting the paper simulated or ran and the ISE reduction it reports.

/// One reported setting: amplitude `a` (% of span), period `hk` and width `tau` (time
/// units of the loop) and the paper's ISE reduction `ISE_PI / ISE_knocker`.
pub type PaperRow = (f64, f64, f64, f64);

/// Table 1: the CSTR with d = 4 %, knocker on at 8 h (hk and tau in hours).
pub const TABLE_1_CSTR: [PaperRow; 4] = [
    (0.8, 0.03, 0.02, 1.7),
    (0.8, 0.07, 0.06, 3.3),
    (1.6, 0.03, 0.02, 5.0),
    (4.0, 0.03, 0.02, 3.4),
];

/// Table 2: the level pilot plant with d = 4 %, hk = 2.5 s, tau = 1 s.
pub const TABLE_2_LEVEL: [PaperRow; 4] = [
    (1.0, 2.5, 1.0, 2.51),
    (2.5, 2.5, 1.0, 10.6),
    (3.25, 2.5, 1.0, 5.2),
    (3.5, 2.5, 1.0, 2.56),
];

/// Section 3.2: the framework's setting on the level loop with d = 6 % (estimated 5.92 %,
/// a = 2.96 %, tau = 1 s, hk = 2.5 s).
pub const SECTION_3_2_LEVEL_D6: [PaperRow; 1] = [(2.96, 2.5, 1.0, 6.4)];

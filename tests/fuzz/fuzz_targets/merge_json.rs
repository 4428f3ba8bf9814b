//! The per-loop JSON that `merge` reads (a result.json and an error.json): never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = knockopt::batch::row_from_json(Some(text), None);
    let _ = knockopt::batch::row_from_json(None, Some(text));
    let mid = (0..=text.len() / 2)
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0);
    let (a, b) = text.split_at(mid);
    let _ = knockopt::batch::row_from_json(Some(a), Some(b));
});

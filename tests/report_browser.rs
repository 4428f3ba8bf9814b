//! `report.html` and `summary.html` in a real browser: headless Chromium driven through
//! ChromeDriver (the W3C WebDriver protocol over HTTP, spoken here with std's TCP stream).
//! The tests load the pages from `file://` URLs, read the rendered DOM and compare with the
//! run's `result.json` and with the library's pick; they take a screenshot and check that it
//! is not blank.
//!
//! They need Debian's `chromium` and `chromium-driver` (`/usr/bin/chromium`,
//! `/usr/bin/chromedriver`, or `KNOCKOPT_CHROMIUM` / `KNOCKOPT_CHROMEDRIVER`), so they are
//! ignored by README's test command; `.ci/run` installs both and runs them with
//! `cargo test --release --test report_browser -- --ignored`.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use knockopt::optimize::run::{OptimizeSettings, run};
use knockopt::optimize::search::Costs;
use knockopt::optimize::validate;
use knockopt::output::plot::Format;
use serde_json::{Value, json};

fn exe(var: &str, default: &str) -> PathBuf {
    std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from)
}

/// A ChromeDriver process and one browser session; both end on drop.
struct Browser {
    driver: Child,
    port: u16,
    session: String,
    _profile: tempfile::TempDir,
}

fn http(port: u16, method: &str, path: &str, body: Option<&Value>) -> Value {
    try_http(port, method, path, body).unwrap_or_else(|e| panic!("{method} {path}: {e}"))
}

/// One HTTP/1.1 request (ChromeDriver refuses HTTP/1.0); the reply's body as JSON.
fn try_http(port: u16, method: &str, path: &str, body: Option<&Value>) -> Result<Value, String> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\nContent-Type: application/json; charset=utf-8\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    let mut buf = [0u8; 65536];
    loop {
        let n = s.read(&mut buf).map_err(|e| e.to_string())?;
        if n == 0 {
            break;
        }
        out.extend_from_slice(&buf[..n]);
        // Stop once the declared body is in (the server may keep the connection open).
        if let Some(end) = find(&out, b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&out[..end]).to_ascii_lowercase();
            if let Some(len) = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok())
                && out.len() >= end + 4 + len
            {
                break;
            }
        }
    }
    let end = find(&out, b"\r\n\r\n").ok_or_else(|| {
        format!(
            "no HTTP reply: {:?}",
            String::from_utf8_lossy(&out).into_owned()
        )
    })?;
    let head = String::from_utf8_lossy(&out[..end]).to_ascii_lowercase();
    let mut payload = out[end + 4..].to_vec();
    if head.contains("transfer-encoding: chunked") {
        let mut dec = Vec::new();
        let mut rest = &payload[..];
        while let Some(e) = find(rest, b"\r\n") {
            let n = usize::from_str_radix(String::from_utf8_lossy(&rest[..e]).trim(), 16)
                .map_err(|e| e.to_string())?;
            if n == 0 {
                break;
            }
            dec.extend_from_slice(&rest[e + 2..e + 2 + n]);
            rest = &rest[e + 2 + n + 2..];
        }
        payload = dec;
    }
    serde_json::from_slice(&payload)
        .map_err(|e| format!("{e}: {}", String::from_utf8_lossy(&payload)))
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

impl Browser {
    fn start() -> Browser {
        let driver_exe = exe("KNOCKOPT_CHROMEDRIVER", "/usr/bin/chromedriver");
        let chromium = exe("KNOCKOPT_CHROMIUM", "/usr/bin/chromium");
        assert!(
            driver_exe.exists() && chromium.exists(),
            "{} or {} is missing: install Debian's chromium and chromium-driver (.ci/run does)",
            driver_exe.display(),
            chromium.display()
        );
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let driver = Command::new(&driver_exe)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver");
        let t0 = Instant::now();
        loop {
            if try_http(port, "GET", "/status", None).is_ok_and(|v| v["value"]["ready"] == true) {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "chromedriver did not start"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        let profile = tempfile::tempdir().unwrap();
        // The flags that keep Chromium off this machine's closed network.
        let args = [
            "--headless=new".to_string(),
            "--no-sandbox".into(),
            "--disable-gpu".into(),
            "--disable-dev-shm-usage".into(),
            "--disable-quic".into(),
            "--no-first-run".into(),
            "--disable-background-networking".into(),
            "--disable-component-update".into(),
            "--disable-sync".into(),
            "--window-size=1300,1400".into(),
            format!("--user-data-dir={}", profile.path().display()),
        ];
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": chromium, "args": args}
        }}});
        let r = http(port, "POST", "/session", Some(&caps));
        let session = r["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {r}"))
            .to_string();
        Browser {
            driver,
            port,
            session,
            _profile: profile,
        }
    }

    fn cmd(&self, method: &str, what: &str, body: Option<Value>) -> Value {
        let r = http(
            self.port,
            method,
            &format!("/session/{}{what}", self.session),
            body.as_ref(),
        );
        assert!(
            r["value"].get("error").is_none(),
            "{method} {what}: {}",
            r["value"]
        );
        r["value"].clone()
    }

    fn open(&self, file: &Path) {
        let url = format!("file://{}", file.canonicalize().unwrap().display());
        self.cmd("POST", "/url", Some(json!({ "url": url })));
        let t0 = Instant::now();
        while self.js("return document.body.getAttribute('data-ready')") != "1" {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "the page did not draw itself: {}",
                self.js("return document.body.innerText")
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn js(&self, script: &str) -> Value {
        self.cmd(
            "POST",
            "/execute/sync",
            Some(json!({"script": script, "args": []})),
        )
    }

    fn find_all(&self, css: &str) -> Vec<String> {
        let v = self.cmd(
            "POST",
            "/elements",
            Some(json!({"using": "css selector", "value": css})),
        );
        v.as_array()
            .unwrap()
            .iter()
            .map(|e| {
                e.as_object()
                    .unwrap()
                    .values()
                    .next()
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect()
    }

    fn find(&self, css: &str) -> String {
        let all = self.find_all(css);
        assert_eq!(all.len(), 1, "{css}: {} elements", all.len());
        all[0].clone()
    }

    fn attr(&self, el: &str, name: &str) -> Value {
        self.cmd("GET", &format!("/element/{el}/attribute/{name}"), None)
    }

    /// Type `text` into the input `css` as a user would (clear, then keys).
    fn type_into(&self, css: &str, text: &str) {
        let el = self.find(css);
        self.cmd("POST", &format!("/element/{el}/clear"), Some(json!({})));
        self.cmd(
            "POST",
            &format!("/element/{el}/value"),
            Some(json!({ "text": text })),
        );
    }

    fn click(&self, el: &str) {
        self.cmd("POST", &format!("/element/{el}/click"), Some(json!({})));
    }

    /// A screenshot, decoded: (width, height, distinct colours, share of non-white pixels).
    fn screenshot(&self, save: &Path) -> (u32, u32, usize, f64) {
        let b64 = self.cmd("GET", "/screenshot", None);
        let bytes = base64(b64.as_str().unwrap());
        std::fs::write(save, &bytes).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let ch = info.color_type.samples();
        let px = &buf[..info.buffer_size()];
        let mut colours = std::collections::HashSet::new();
        let mut ink = 0usize;
        for p in px.chunks(ch) {
            colours.insert(p[..3.min(ch)].to_vec());
            if p[..3.min(ch)].iter().any(|&c| c < 240) {
                ink += 1;
            }
        }
        let n = px.len() / ch;
        (
            info.width,
            info.height,
            colours.len(),
            ink as f64 / n as f64,
        )
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = try_http(
            self.port,
            "DELETE",
            &format!("/session/{}", self.session),
            None,
        );
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

fn base64(s: &str) -> Vec<u8> {
    let val = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => (c - b'A') as u32,
            b'a'..=b'z' => (c - b'a' + 26) as u32,
            b'0'..=b'9' => (c - b'0' + 52) as u32,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c}"),
        }
    };
    let s: Vec<u8> = s.bytes().filter(|c| *c != b'=' && *c != b'\n').collect();
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    for chunk in s.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= val(c) << (18 - 6 * i);
        }
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..chunk.len() - 1]);
    }
    out
}

fn pick_text(p: Option<usize>) -> String {
    p.map_or("off".into(), |k| k.to_string())
}

#[test]
#[ignore = "needs chromium and chromedriver (.ci/run installs them)"]
fn front_report_shows_the_run_and_moves_the_pick_as_the_library_does() {
    let cfg = knockopt::load("problems/third-order.toml").unwrap();
    let costs = Costs {
        per_1000_reversals: 0.5,
        variability_per_hour: Some(10.0),
        max_reversals_per_hour: None,
        worst_band: false,
    };
    let r = run(
        &cfg,
        &OptimizeSettings {
            costs,
            source: "problems/third-order.toml".into(),
            ..Default::default()
        },
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    r.write_dir(dir.path(), Format::Svg).unwrap();
    let result: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("result.json")).unwrap())
            .unwrap();
    let front = result["validation"]["front"].as_array().unwrap().len();
    assert!(front >= 5, "a front to look at: {front}");

    let b = Browser::start();
    b.open(&dir.path().join("report.html"));
    // Every front member in each of the three linked projections.
    for panel in ["p-wear", "p-energy", "p-wear-energy"] {
        let n = b.find_all(&format!("#{panel} circle.pt.front")).len();
        assert_eq!(n, front, "{panel}");
    }
    assert_eq!(b.find_all("#front-table tbody tr").len(), front);
    // At the run's own costs the page shows the run's pick.
    let pick = b.find("#pick");
    let expected = match &result["pick"] {
        Value::Null => "off".to_string(),
        v => v.as_u64().unwrap().to_string(),
    };
    assert_eq!(b.attr(&pick, "data-k"), expected.as_str());

    // Both inputs set by typing: the live pick is the library's at those costs (on this
    // loop every front member reverses more often than the knocker-off loop, so a pure
    // wear cost recommends the knocker off).
    let mut seen_off = false;
    for (value, per1000) in [
        ("10", "0.5"),
        ("100", "0.01"),
        ("3", "2"),
        ("1", "20"),
        ("0", "5"),
        ("0.01", "50"),
        ("0.75", "0.3"),
    ] {
        b.type_into("#value-per-hour", value);
        b.type_into("#cost-per-1000", per1000);
        let c = Costs {
            per_1000_reversals: per1000.parse().unwrap(),
            variability_per_hour: Some(value.parse().unwrap()),
            max_reversals_per_hour: None,
            worst_band: false,
        };
        let lib = validate::pick(&r.validation, &c);
        seen_off |= lib.is_none();
        let shown = b.attr(&b.find("#pick"), "data-k");
        assert_eq!(
            shown,
            pick_text(lib).as_str(),
            "value {value}/h, {per1000} per 1000 reversals"
        );
    }
    assert!(seen_off, "the knocker-off outcome was tried");

    // Clicking a point shows its setting and its trace against the knocker-off loop.
    // (A point not covered by a neighbour: the one the user's pointer would reach.)
    let k = b
        .js("for (const c of document.querySelectorAll('#p-energy circle.pt.front')) { const r = c.getBoundingClientRect(); if (document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2) === c) return Number(c.getAttribute('data-k')); } return null;")
        .as_u64()
        .expect("an uncovered front point") as usize;
    let dot = b.find_all(&format!("#p-energy circle.pt.front[data-k='{k}']"));
    assert_eq!(dot.len(), 1);
    b.click(&dot[0]);
    let shown = b.js("return document.querySelector('#details h2').textContent");
    assert!(
        shown.as_str().unwrap().starts_with(&format!("Setting {k}")),
        "{shown}"
    );
    let a = format!("{:.4} % of span", r.validation.candidates[k].setting.a);
    let table = b.js("return document.querySelector('#setting').innerText");
    assert!(table.as_str().unwrap().contains(&a), "{table}");
    assert_eq!(
        b.find_all("#trace polyline").len(),
        6,
        "3 signals x (setting, off)"
    );
    // The same point is highlighted in all three projections.
    assert_eq!(b.find_all("circle.pt.sel").len(), 3);

    let (w, h, colours, ink) = b.screenshot(&dir.path().join("report.png"));
    assert!(w >= 800 && h >= 600, "{w}x{h}");
    assert!(
        colours > 20 && ink > 0.05,
        "blank screenshot? {colours} colours, {ink} ink"
    );
}

#[test]
#[ignore = "needs chromium and chromedriver (.ci/run installs them)"]
fn batch_summary_sorts_loops_by_cost_saved() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("in");
    std::fs::create_dir_all(&inp).unwrap();
    for f in ["level-d4.toml", "first-order.toml", "third-order.toml"] {
        std::fs::copy(Path::new("problems").join(f), inp.join(f)).unwrap();
    }
    let out = dir.path().join("out");
    let st = Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .args([
            "batch",
            inp.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--budget", "80", "--variability-cost", "10"])
        .args(["--cost-per-1000-reversals", "0.5"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let loops = csv.lines().count() - 1;
    assert_eq!(loops, 3);

    let b = Browser::start();
    b.open(&out.join("summary.html"));
    let saved = |b: &Browser| -> Vec<String> {
        b.js("return Array.from(document.querySelectorAll('#loops tbody tr')).map(r => r.getAttribute('data-id') + '=' + r.children[10].textContent)")
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect()
    };
    let num = |s: &String| {
        s.split('=')
            .nth(1)
            .unwrap()
            .parse::<f64>()
            .unwrap_or(f64::NAN)
    };
    let rows = saved(&b);
    assert_eq!(rows.len(), loops);
    // Sorted by cost saved, largest first.
    let vals: Vec<f64> = rows.iter().map(num).collect();
    assert!(
        vals.iter().take_while(|x| x.is_finite()).count()
            == vals.iter().filter(|x| x.is_finite()).count()
            && vals
                .iter()
                .filter(|x| x.is_finite())
                .collect::<Vec<_>>()
                .windows(2)
                .all(|w| w[0] >= w[1]),
        "not by saved cost, descending (loops without one last): {rows:?}"
    );
    // Each loop's saving is its knocker-off cost less its recommendation's, from the rows.
    for line in csv.lines().skip(1) {
        let id = line.split(',').next().unwrap();
        let v: Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("loops").join(id).join("result.json")).unwrap(),
        )
        .unwrap();
        let row = &v["row"];
        if let (Some(off), Some(c)) = (
            row["off_cost_per_hour"].as_f64(),
            row["cost_per_hour"].as_f64(),
        ) {
            let shown = rows
                .iter()
                .find(|r| r.starts_with(&format!("{id}=")))
                .unwrap();
            assert_eq!(shown, &format!("{id}={:.3}", off - c));
        }
    }
    // A click on the header turns the order round.
    let th = b.find("#loops th[data-key='saved_per_hour']");
    b.click(&th);
    // (Loops without a saving stay last either way.)
    let asc: Vec<f64> = saved(&b)
        .iter()
        .map(num)
        .filter(|x| x.is_finite())
        .collect();
    let mut rev: Vec<f64> = vals.iter().copied().filter(|x| x.is_finite()).collect();
    rev.reverse();
    assert_eq!(
        asc.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        rev.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    // Sorting by wear rate works too.
    let th = b.find("#loops th[data-key='reversals_per_hour']");
    b.click(&th);
    let (_, _, colours, ink) = b.screenshot(&dir.path().join("summary.png"));
    assert!(colours > 5 && ink > 0.01, "{colours} colours, {ink} ink");
}

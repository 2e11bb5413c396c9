//! `funnelrt rate-sweep` says per row whether its rate is one the setup certificate covers: a
//! row below the lowest admissible rate passed setup but ran uncertified, a row the sampled
//! criterion refuses says so, and the summary names the lowest rate covered (before, the
//! refusals' "lowest admissible rate 106.2 Hz" stood next to rows from 35 Hz that had passed
//! setup, with nothing telling them apart).

mod common;

/// The verdict column of a sweep row: its rate (Hz) and the verdict's text.
fn verdict(line: &str) -> (f64, String) {
    let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
    let last = cells.last().unwrap().to_string();
    // A refused row has no figures; its rate is in the setup error's text only.
    let rate = cells
        .get(11)
        .and_then(|c| c.parse().ok())
        .unwrap_or(f64::NAN);
    (rate, last)
}

#[test]
fn every_row_of_the_rate_sweep_says_whether_the_certificate_covers_its_rate() {
    let dir = common::out_dir("rate_sweep_cli");
    let scenario = common::with_horizon("b-mismatch.toml", 0.3, &dir);
    let out = common::funnelrt(&[
        "rate-sweep",
        scenario.to_str().unwrap(),
        "--rates",
        "1000,60,30",
        "--work",
        dir.join("work").to_str().unwrap(),
    ]);
    let stdout = common::text(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        common::text(&out.stderr)
    );
    let rows: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("| B-mismatch"))
        .collect();
    assert_eq!(rows.len(), 6, "{stdout}");
    let header = stdout.lines().next().unwrap();
    assert!(
        header.ends_with("rate vs the certificate's lowest admissible rate |"),
        "{header}"
    );
    let (mut covered, mut below, mut refused) = (0, 0, 0);
    for row in &rows {
        let (rate, text) = verdict(row);
        if text == "refused at setup" {
            assert!(row.contains("setup failed:"), "{row}");
            refused += 1;
            continue;
        }
        // "covered (lowest admissible X Hz)" or "BELOW the lowest admissible X Hz: ...": the
        // verdict agrees with the row's own rate.
        let hz: f64 = text
            .split("lowest admissible ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("no lowest admissible rate in `{text}`"));
        if text.starts_with("covered") {
            assert!(rate >= hz, "{row}");
            covered += 1;
        } else {
            assert!(text.starts_with("BELOW") && rate < hz, "{row}");
            below += 1;
        }
    }
    // 1000 Hz is covered for both controllers, 60 Hz for neither, 30 Hz refused at setup.
    assert_eq!((covered, below, refused), (2, 2, 2), "{stdout}");
    for choice in ["`fb`", "`ff+fb`"] {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("- {choice}:")))
            .unwrap_or_else(|| panic!("no summary line for {choice}:\n{stdout}"));
        assert!(
            line.contains("its certificate covers") && line.contains("rows below ran uncertified"),
            "{line}"
        );
    }
}

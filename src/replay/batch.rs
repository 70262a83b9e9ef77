//! Several bags in one `dfps-nav replay`: each is replayed exactly as it would be alone, into its own output
//! directory, and a table sets the results side by side. A bag that fails is reported, and the others still
//! run, so one bad recording in a folder of them loses nothing.

use std::collections::HashSet;
use std::fmt::Write;
use std::path::{Path, PathBuf};

use super::Report;

/// One bag's replay, or why it failed.
#[derive(Debug)]
pub struct BagOutcome {
    /// The bag as given on the command line.
    pub bag: PathBuf,
    /// Its report, or the error message.
    pub result: Result<Report, String>,
}

/// The output directory of each bag under `out`: the bag's own name (its directory or file name), with `-2`,
/// `-3`, … added where two bags share a name (`day1/rec` and `day2/rec` → `rec`, `rec-2`), or take the name
/// of the summary file beside them.
pub fn out_dirs(bags: &[PathBuf], out: &Path) -> Vec<PathBuf> {
    let mut taken = HashSet::from([SUMMARY_CSV.to_owned()]);
    bags.iter()
        .map(|b| {
            let base = b
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .filter(|n| !n.is_empty() && n != "." && n != "..")
                .unwrap_or_else(|| "bag".to_owned());
            let mut name = base.clone();
            let mut k = 2;
            while !taken.insert(name.clone()) {
                name = format!("{base}-{k}");
                k += 1;
            }
            out.join(name)
        })
        .collect()
}

/// The side-by-side table: per bag, the bag time, ticks, the share of ticks that drove, the last tick's
/// outcome, the smallest scan clearance while driving and the agreement with the recorded command; then the
/// failures.
pub fn table(outcomes: &[BagOutcome]) -> String {
    let failed = outcomes.iter().filter(|o| o.result.is_err()).count();
    let mut s = String::new();
    let _ = writeln!(s, "{} bags: {} replayed, {failed} failed", outcomes.len(), outcomes.len() - failed);
    let name = |o: &BagOutcome| o.bag.display().to_string();
    let width = outcomes.iter().map(|o| name(o).chars().count()).max().unwrap_or(3).max(3);
    let _ = writeln!(
        s,
        "{:<width$}  {:>7}  {:>6}  {:>7}  {:<14}  {:>13}  {:>9}",
        "bag", "bag s", "ticks", "driving", "final", "min clearance", "cos. rec."
    );
    for o in outcomes {
        let Ok(r) = &o.result else { continue };
        let driving = if r.ticks > 0 { 100.0 * r.driving_ticks as f64 / r.ticks as f64 } else { 0.0 };
        let clearance = r.min_clearance.map_or_else(|| "-".to_owned(), |(c, _)| format!("{c:.3} m"));
        let cosine = r
            .agreement
            .as_ref()
            .and_then(|a| a.cosine_similarity)
            .map_or_else(|| "-".to_owned(), |c| format!("{c:.3}"));
        let _ = writeln!(
            s,
            "{:<width$}  {:>7.1}  {:>6}  {:>6.1}%  {:<14}  {:>13}  {:>9}",
            name(o),
            r.duration_s,
            r.ticks,
            driving,
            r.final_decision,
            clearance,
            cosine
        );
    }
    for o in outcomes {
        if let Err(e) = &o.result {
            let _ = writeln!(s, "failed: {}: {e}", name(o));
        }
    }
    s
}

/// The file [`summary_csv`] is written to, in the output directory beside the bags' own.
pub const SUMMARY_CSV: &str = "summary.csv";

/// Header of `summary.csv`.
pub const SUMMARY_CSV_HEADER: &str = "bag,status,duration_s,ticks,driving_ticks,escape_ticks,final,\
min_clearance_m,min_clearance_t_s,speed_mean,speed_max,plans_received,plans_rejected,cmd_vel_pairs,\
cmd_vel_mae_norm,cmd_vel_cosine,error";

/// `summary.csv`: the table's figures and a few more, one row per bag in the order given, for a spreadsheet or
/// pandas. A failed bag has `status` `error` and its message in `error`; a figure a bag has none of is empty.
pub fn summary_csv(outcomes: &[BagOutcome]) -> String {
    let mut s = String::from(SUMMARY_CSV_HEADER);
    s.push('\n');
    for o in outcomes {
        let bag = csv_field(&o.bag.display().to_string());
        let row = match &o.result {
            Ok(r) => {
                let opt = |v: Option<f64>| v.map_or_else(String::new, |v| v.to_string());
                let a = r.agreement.as_ref();
                [
                    bag,
                    "ok".into(),
                    r.duration_s.to_string(),
                    r.ticks.to_string(),
                    r.driving_ticks.to_string(),
                    r.escape_ticks.to_string(),
                    csv_field(&r.final_decision),
                    opt(r.min_clearance.map(|(c, _)| c as f64)),
                    opt(r.min_clearance.map(|(_, t)| t)),
                    r.speed.mean.to_string(),
                    r.speed.max.to_string(),
                    r.plans_received.to_string(),
                    r.plans_rejected.to_string(),
                    opt(a.map(|a| a.pairs as f64)),
                    opt(a.map(|a| a.mae_norm)),
                    opt(a.and_then(|a| a.cosine_similarity)),
                    String::new(),
                ]
            }
            Err(e) => {
                let mut row: [String; 17] = Default::default();
                row[0] = bag;
                row[1] = "error".into();
                row[16] = csv_field(e);
                row
            }
        };
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

/// A CSV field, quoted (RFC 4180) when it holds a comma, a quote or a line break.
fn csv_field(v: &str) -> String {
    if v.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bags_that_share_a_name_get_their_own_directories() {
        let bags: Vec<PathBuf> = ["day1/rec", "day2/rec", "x/run_0.mcap", "rec", "/", "day3/rec/", "summary.csv"]
            .iter()
            .map(PathBuf::from)
            .collect();
        let dirs = out_dirs(&bags, Path::new("out"));
        let names: Vec<_> = dirs.iter().map(|d| d.strip_prefix("out").unwrap().to_str().unwrap()).collect();
        assert_eq!(names, ["rec", "rec-2", "run_0.mcap", "rec-3", "bag", "rec-4", "summary.csv-2"]);
    }

    #[test]
    fn the_table_lists_failures_after_the_replays() {
        let outcomes = [
            BagOutcome { bag: "a".into(), result: Err("cannot open bag `a`".into()) },
            BagOutcome { bag: "b".into(), result: Err("no scan topic".into()) },
        ];
        let t = table(&outcomes);
        assert!(t.starts_with("2 bags: 0 replayed, 2 failed\n"), "{t}");
        assert!(t.contains("failed: a: cannot open bag `a`\nfailed: b: no scan topic\n"), "{t}");
        let csv = summary_csv(&outcomes);
        let lines: Vec<_> = csv.lines().collect();
        assert_eq!(lines[0], SUMMARY_CSV_HEADER);
        let columns = SUMMARY_CSV_HEADER.split(',').count();
        assert_eq!(lines[2], format!("b,error{}no scan topic", ",".repeat(columns - 2)));
    }

    #[test]
    fn csv_fields_with_commas_or_quotes_are_quoted() {
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
    }
}

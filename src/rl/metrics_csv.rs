//! Reading a run's `metrics.csv` back: one parser for the curves `dfps-nav plot` draws and the diagnostics the
//! experiment report sets beside each run. The trainer writes the file (`rl::train`); its columns are named by
//! the header, and a run resumed from an older checkpoint may have more columns than its early rows.

use std::collections::BTreeMap;

/// A `metrics.csv` as a table of numbers. A blank or non-numeric cell (the evaluation columns of an iteration
/// without an evaluation, a row cut short) reads as NaN.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetricsCsv {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl MetricsCsv {
    /// Parse the file's text; blank lines are skipped. Fails only on a file without a header.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<String> = lines.next().ok_or("empty file")?.split(',').map(|h| h.trim().to_string()).collect();
        let rows = lines
            .map(|l| {
                let mut cells: Vec<f64> = l.split(',').map(|v| v.trim().parse().unwrap_or(f64::NAN)).collect();
                cells.resize(header.len(), f64::NAN);
                cells
            })
            .collect();
        Ok(Self { header, rows })
    }

    /// The column names, in file order.
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// Number of rows (iterations logged).
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True without a single row.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Column `name`, one value per row; `None` when the file has no such column.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.header.iter().position(|h| h == name)?;
        Some(self.rows.iter().map(|r| r[c]).collect())
    }

    /// Row `i` by column name, without its NaN (blank) cells.
    pub fn row(&self, i: usize) -> Option<BTreeMap<String, f64>> {
        let r = self.rows.get(i)?;
        Some(self.header.iter().zip(r).filter(|(_, v)| !v.is_nan()).map(|(k, &v)| (k.clone(), v)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blank_and_missing_cells_read_as_nan_and_rows_skip_them() {
        let t = MetricsCsv::parse("iteration,env_steps,eval_spl\n1,100,\n\n2,200,0.5\n3\n").unwrap();
        assert_eq!((t.len(), t.header().len()), (3, 3));
        assert_eq!(t.column("env_steps").unwrap()[..2], [100.0, 200.0]);
        let spl = t.column("eval_spl").unwrap();
        assert!(spl[0].is_nan() && spl[1] == 0.5 && spl[2].is_nan());
        assert!(t.column("nope").is_none());
        assert_eq!(t.row(1).unwrap()["eval_spl"], 0.5);
        assert!(!t.row(0).unwrap().contains_key("eval_spl"));
        assert!(t.row(3).is_none());
        assert!(MetricsCsv::parse("\n").is_err());
        assert!(MetricsCsv::parse("iteration\n").unwrap().is_empty());
    }
}

//! Flight logs as CSV: one header line, then `time_us,<values...>` rows.
//!
//! Values are written with ryu, the shortest representation that parses
//! back to the same f64, so numpy/pandas recover the logged bits exactly
//! (NaN is written as `NaN`, infinities as `inf`/`-inf`, which both accept).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Columns of `truth.csv`, `time_us` first: written by `sitl`, read back by
/// `autopilot fly`; one definition so the two cannot drift (docs/logs.md).
pub const TRUTH_COLUMNS: [&str; 19] = [
    "time_us",
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "qw",
    "qx",
    "qy",
    "qz",
    "wx_radps",
    "wy_radps",
    "wz_radps",
    "f1_n",
    "f2_n",
    "f3_n",
    "f4_n",
    "on_ground",
];

/// A CSV log with a fixed set of columns after `time_us`.
#[derive(Debug)]
pub struct CsvLog {
    out: BufWriter<File>,
    n_values: usize,
}

impl CsvLog {
    /// Creates (truncates) `path`, creating parent directories, and writes the
    /// header `time_us,<columns...>`. Column names must not contain commas,
    /// quotes or newlines (they are written verbatim).
    pub fn create(path: &Path, columns: &[&str]) -> io::Result<CsvLog> {
        if let Some(bad) = columns
            .iter()
            .find(|c| c.is_empty() || c.contains([',', '"', '\n', '\r']))
        {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("csv column name {bad:?} is empty or contains , \" or a newline"),
            ));
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut out = BufWriter::with_capacity(64 * 1024, File::create(path)?);
        out.write_all(b"time_us")?;
        for c in columns {
            out.write_all(b",")?;
            out.write_all(c.as_bytes())?;
        }
        out.write_all(b"\n")?;
        Ok(CsvLog {
            out,
            n_values: columns.len(),
        })
    }

    /// Appends one row. `values.len()` must equal the number of columns (a
    /// short row would silently shift every later column in analysis).
    pub fn row(&mut self, time_us: u64, values: &[f64]) -> io::Result<()> {
        if values.len() != self.n_values {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "csv row has {} values for {} columns",
                    values.len(),
                    self.n_values
                ),
            ));
        }
        write!(self.out, "{time_us}")?;
        // ryu: the shortest representation that parses back to the same bits, as
        // `{}` would give, at a fraction of the cost (two logs are written per
        // lockstep step, so this sits on the real-time path).
        let mut buf = ryu::Buffer::new();
        for v in values {
            self.out.write_all(b",")?;
            self.out.write_all(buf.format(*v).as_bytes())?;
        }
        self.out.write_all(b"\n")
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Drop for CsvLog {
    /// Flushes so a log is complete when its owner goes out of scope; errors
    /// cannot be reported from drop, call [`CsvLog::flush`] to see them.
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir()
            .join(format!("simlink-csv-{}", std::process::id()))
            .join("nested")
            .join(name)
    }

    #[test]
    fn values_read_back_bit_exact_and_file_complete_after_drop() {
        let path = tmp("log.csv");
        let values: Vec<[f64; 4]> = (0..1000)
            .map(|i| {
                let x = f64::from(i);
                [
                    x * 0.1,
                    (x * 0.37).sin() * 1e-9,
                    1.0 / 3.0 + x,
                    -x * 6.02e23,
                ]
            })
            .collect();
        {
            let mut log = CsvLog::create(&path, &["a", "b", "c", "d"]).unwrap();
            for (i, v) in values.iter().enumerate() {
                log.row(1000 * i as u64, v).unwrap();
            }
            assert!(log.row(0, &[1.0]).is_err());
            // no explicit flush: drop must do it
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("time_us,a,b,c,d"));
        let mut n = 0;
        for (i, (line, want)) in lines.zip(&values).enumerate() {
            let mut f = line.split(',');
            assert_eq!(f.next().unwrap().parse::<u64>().unwrap(), 1000 * i as u64);
            for w in want {
                let got: f64 = f.next().unwrap().parse().unwrap();
                // Bound: exact, bit for bit.
                assert_eq!(got.to_bits(), w.to_bits());
            }
            assert!(f.next().is_none());
            n += 1;
        }
        assert_eq!(n, 1000);
        assert!(text.ends_with('\n'));
        std::fs::remove_dir_all(path.parent().unwrap().parent().unwrap()).unwrap();
    }

    #[test]
    fn bad_column_names_are_refused() {
        let path = tmp("bad.csv");
        assert!(CsvLog::create(&path, &["a,b"]).is_err());
        assert!(CsvLog::create(&path, &[""]).is_err());
    }
}

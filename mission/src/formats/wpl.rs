//! QGC WPL 110: the text format of MAVProxy's `wp load` / `wp save` and
//! Mission Planner (pymavlink `mavwp.py` reads and writes it so).
//!
//! ```text
//! QGC WPL 110   (fields tab-separated in the file; spaces here)
//! 0  1  0  16  0  0  0  0  43.07  -89.40  270.0  1
//! 1  0  3  22  0  0  0  nan  0  0  1.2  1
//! ```
//!
//! A header line, then one line per item, 12 fields separated by tabs (any
//! whitespace is read): INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z
//! AUTOCONTINUE. Line 0 (INDEX 0) is home, as ArduPilot numbers a mission.
//! Numbers are written in the shortest form that reads back to the same f64
//! (so a file round-trips exactly); "nan" is a parameter left out. Lines
//! starting with `#` and blank lines are skipped.

use super::{check_home, check_row, FileMission, FormatError, Row};

pub const HEADER: &str = "QGC WPL 110";

/// The names of the 12 columns, 1-based in errors.
pub const COLUMNS: [&str; 12] = [
    "INDEX",
    "CURRENT",
    "FRAME",
    "COMMAND",
    "P1",
    "P2",
    "P3",
    "P4",
    "X",
    "Y",
    "Z",
    "AUTOCONTINUE",
];

fn num(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else {
        format!("{v}")
    }
}

/// The file's text: header, home row (frame GLOBAL, altitude AMSL), items.
pub fn write(m: &FileMission) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    let [lat, lon, alt] = m.home;
    s.push_str(&format!(
        "0\t1\t0\t16\t0\t0\t0\t0\t{}\t{}\t{}\t1\n",
        num(lat),
        num(lon),
        num(alt)
    ));
    for (i, r) in m.rows.iter().enumerate() {
        s.push_str(&format!(
            "{}\t0\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            i + 1,
            r.frame,
            r.command,
            num(r.params[0]),
            num(r.params[1]),
            num(r.params[2]),
            num(r.params[3]),
            num(r.x),
            num(r.y),
            num(r.z),
            u8::from(r.autocontinue)
        ));
    }
    s
}

/// Reads a QGC WPL 110 file (see the module docs).
pub fn read(text: &str) -> Result<FileMission, FormatError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (hl, header) = lines.next().ok_or(FormatError {
        line: 1,
        column: 1,
        what: format!("empty file: expected the header '{HEADER}'"),
    })?;
    if header.split_whitespace().collect::<Vec<_>>() != ["QGC", "WPL", "110"] {
        return Err(FormatError {
            line: hl,
            column: 1,
            what: format!("header '{header}': expected '{HEADER}'"),
        });
    }
    let mut home = None;
    let mut rows = Vec::new();
    for (index, (ln, line)) in lines.enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != COLUMNS.len() {
            return Err(FormatError {
                line: ln,
                column: fields.len().min(COLUMNS.len()) + 1,
                what: format!(
                    "{} fields, expected 12 ({})",
                    fields.len(),
                    COLUMNS.join(" ")
                ),
            });
        }
        let err = |col: usize, what: String| FormatError {
            line: ln,
            column: col + 1,
            what: format!("{}: {what}", COLUMNS[col]),
        };
        let int = |col: usize, max: u32| -> Result<u32, FormatError> {
            fields[col]
                .parse::<u32>()
                .ok()
                .filter(|v| *v <= max)
                .ok_or_else(|| {
                    err(
                        col,
                        format!("'{}' is not an integer 0..={max}", fields[col]),
                    )
                })
        };
        let real = |col: usize| -> Result<f64, FormatError> {
            fields[col]
                .parse::<f64>()
                .map_err(|_| err(col, format!("'{}' is not a number", fields[col])))
        };
        let seq = int(0, u32::from(u16::MAX))?;
        if seq as usize != index {
            return Err(err(0, format!("{seq} out of order: expected {index}")));
        }
        int(1, 1)?;
        let frame = int(2, 255)? as u8;
        let command = int(3, u32::from(u16::MAX))? as u16;
        let params = [real(4)?, real(5)?, real(6)?, real(7)?];
        let (x, y, z) = (real(8)?, real(9)?, real(10)?);
        let autocontinue = int(11, 1)? == 1;
        if index == 0 {
            let h = [x, y, z];
            check_home(&h, |i| (ln, 9 + i))?;
            home = Some(h);
            continue;
        }
        let row = Row {
            frame,
            command,
            params,
            x,
            y,
            z,
            autocontinue,
        };
        let col_of = [3, 4, 9, 10, 11];
        check_row(&row, |f| (ln, col_of[f]))?;
        rows.push(row);
    }
    let home = home.ok_or(FormatError {
        line: hl + 1,
        column: 1,
        what: "no home row (INDEX 0)".into(),
    })?;
    Ok(FileMission { home, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> FileMission {
        FileMission {
            home: [43.0735283, -89.4012302, 266.5],
            rows: vec![
                Row {
                    frame: 3,
                    command: 22,
                    params: [0.0, 0.0, 0.0, f64::NAN],
                    x: 0.0,
                    y: 0.0,
                    z: 1.2,
                    autocontinue: true,
                },
                Row {
                    frame: 2,
                    command: 31010,
                    params: [0.05, 0.1, 1.0 / 3.0, 0.0],
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    autocontinue: true,
                },
            ],
        }
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let m = sample();
        let text = write(&m);
        assert!(text.starts_with("QGC WPL 110\n0\t1\t0\t16\t"));
        let back = read(&text).expect("reads what it wrote");
        assert_eq!(back.home, m.home);
        assert_eq!(back.rows.len(), 2);
        assert!(back.rows[0].params[3].is_nan());
        assert_eq!(back.rows[1].params[2].to_bits(), (1.0f64 / 3.0).to_bits());
    }

    fn error(text: &str) -> FormatError {
        read(text).expect_err("malformed")
    }

    #[test]
    fn malformed_files_name_line_and_column() {
        let good = write(&sample());
        let e = error(&good.replace("QGC WPL 110", "QGC WPL 100"));
        assert_eq!((e.line, e.column), (1, 1), "{e}");
        // A missing column on the third line (item 1).
        let lines: Vec<&str> = good.lines().collect();
        let short = lines[2].rsplit_once('\t').map(|(a, _)| a).unwrap_or("");
        let e = error(&format!("{}\n{}\n{short}\n", lines[0], lines[1]));
        assert_eq!((e.line, e.column), (3, 12), "{e}");
        // NaN where a number is needed: z of the take-off (column 11).
        let e = error(&good.replacen("\t1.2\t", "\tnan\t", 1));
        assert_eq!((e.line, e.column), (3, 11), "{e}");
        // Not a number at all.
        let e = error(&good.replacen("\t1.2\t", "\tabc\t", 1));
        assert_eq!((e.line, e.column), (3, 11), "{e}");
        // An unknown command (column 4).
        let e = error(&good.replacen("\t22\t", "\t999\t", 1));
        assert_eq!((e.line, e.column), (3, 4), "{e}");
        assert!(e.to_string().contains("unknown command 999"), "{e}");
        // Out of order.
        let e = error(&good.replacen("\n1\t0\t", "\n5\t0\t", 1));
        assert_eq!((e.line, e.column), (3, 1), "{e}");
        // No home.
        let e = error("QGC WPL 110\n");
        assert_eq!(e.line, 2, "{e}");
    }

    #[test]
    fn mission_planner_style_file_reads() {
        // Spaces instead of tabs, a comment, trailing blank line, 0/1 flags.
        let text = "QGC WPL 110\n# from Mission Planner\n0 1 0 16 0 0 0 0 43.1 -89.4 270 1\n1 0 3 22 0 0 0 0 0 0 2 1\n2 0 3 16 0 0 0 0 43.10001 -89.4 2 1\n3 0 3 20 0 0 0 0 0 0 0 1\n\n";
        let m = read(text).expect("reads");
        assert_eq!(m.rows.len(), 3);
        assert_eq!(m.rows[2].command, 20);
        assert_eq!(m.home, [43.1, -89.4, 270.0]);
    }
}

//! ASCII maps: one row per line, north at the top; `.` free, `#` obstacle,
//! `S` a free launch cell. Blank lines and lines starting with `;` are
//! comments.

use super::{Area, AreaError, Grid, Neighbourhood};

/// Parses an ASCII map. `name` is used in error messages.
pub fn parse_ascii(
    name: &str,
    text: &str,
    cell_m: f64,
    neighbourhood: Neighbourhood,
) -> Result<Area, AreaError> {
    let mut free = Vec::new();
    let mut starts = Vec::new();
    let mut width: Option<(usize, usize)> = None; // (width, line number)
    let mut rows = 0u32;
    for (idx, raw) in text.lines().enumerate() {
        let lineno = idx + 1;
        let line = raw.trim_end();
        if line.trim_start().is_empty() || line.trim_start().starts_with(';') {
            continue;
        }
        let chars: Vec<char> = line.chars().collect();
        match width {
            None => width = Some((chars.len(), lineno)),
            Some((w, first)) if w != chars.len() => {
                return Err(AreaError::new(
                    name,
                    Some(format!("{lineno}")),
                    format!(
                        "row has {} cells but the first row (line {first}) has {w}; every row must be equally wide (pad with '#')",
                        chars.len()
                    ),
                ));
            }
            Some(_) => {}
        }
        for (col, ch) in chars.iter().enumerate() {
            match ch {
                '.' => free.push(true),
                '#' => free.push(false),
                'S' => {
                    starts.push(rows * chars.len() as u32 + col as u32);
                    free.push(true);
                }
                other => {
                    return Err(AreaError::new(
                        name,
                        Some(format!("{lineno}:{}", col + 1)),
                        format!(
                            "unknown character {other:?}; use '.' for a free cell, '#' for an obstacle, 'S' for a launch cell"
                        ),
                    ));
                }
            }
        }
        rows += 1;
    }
    let Some((cols, _)) = width else {
        return Err(AreaError::new(
            name,
            None,
            "the map has no rows (only blank or ';' comment lines)",
        ));
    };
    let grid = Grid::new(rows, cols as u32, cell_m, free).with_neighbourhood(neighbourhood);
    let area = Area { grid, starts, source: name.to_string(), outline: Default::default() };
    if area.grid.free_count() == 0 {
        return Err(AreaError::new(name, None, "the map has no free cell ('.' or 'S')"));
    }
    Ok(area)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Area, AreaError> {
        parse_ascii("m.txt", text, 10.0, Neighbourhood::Eight)
    }

    #[test]
    fn parses_rows_comments_and_starts() {
        let a = parse("; a comment\n\n..S\n#..\n").unwrap();
        assert_eq!((a.grid.rows(), a.grid.cols()), (2, 3));
        assert_eq!(a.starts, vec![2]);
        assert!(!a.grid.is_free(3));
        assert_eq!(a.grid.free_count(), 5);
    }

    #[test]
    fn ragged_rows_name_the_line() {
        let e = parse("...\n..\n").unwrap_err();
        assert_eq!(e.location.as_deref(), Some("2"));
        assert!(e.to_string().starts_with("m.txt:2: row has 2 cells"), "{e}");
    }

    #[test]
    fn unknown_characters_name_line_and_column() {
        let e = parse("...\n.x.\n").unwrap_err();
        assert_eq!(e.location.as_deref(), Some("2:2"));
        assert!(e.message.contains("'x'"), "{e}");
    }

    #[test]
    fn empty_and_all_obstacle_maps_are_refused() {
        assert!(parse("; nothing\n\n").unwrap_err().message.contains("no rows"));
        assert!(parse("##\n##\n").unwrap_err().message.contains("no free cell"));
    }

    #[test]
    fn disconnected_regions_are_reported() {
        let a = parse("..#..\n..#..\n").unwrap();
        let e = a.check_connected().unwrap_err();
        assert!(e.message.contains("2 separate regions"), "{e}");
    }

    #[test]
    fn start_checks() {
        let a = parse("..#\n...\n").unwrap();
        assert!(a.start_from_rowcol("0,2").unwrap_err().message.contains("obstacle"));
        assert!(a.start_from_rowcol("5,0").unwrap_err().message.contains("outside"));
        assert!(a.start_from_rowcol("x").unwrap_err().message.contains("ROW,COL"));
        assert_eq!(a.start_from_rowcol("1,2").unwrap(), 5);
    }
}

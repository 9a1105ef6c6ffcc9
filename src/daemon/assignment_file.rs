//! Reading an assignment file from disk (size-limited, errors naming the
//! file): the planner only parses text, it never opens files.

use crate::plan::{Assignment, AssignmentError};
use std::path::Path;

/// Reads and checks the assignment file at `path`.
pub fn load(path: &Path) -> Result<Assignment, AssignmentError> {
    let name = path.display().to_string();
    let text = crate::limited::read_text(path, crate::limited::PLAN_BYTES).map_err(|e| {
        AssignmentError {
            source_name: name.clone(),
            field: "(file)".into(),
            message: format!("cannot read: {e}"),
        }
    })?;
    Assignment::parse(&name, &text)
}

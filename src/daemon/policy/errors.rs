//! Why the policy refused or failed a request, typed so the control API
//! answers with a status a client can act on: try again later (409), fix
//! the request (422), look at the autopilot (502) or at the daemon (500).

/// A policy failure; the text says what happened and what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// Not possible in the vehicle's present state: not armed, not in its
    /// mission mode, below survey height, its mission or current item not
    /// known yet, armed when it must be on the ground, nothing assigned.
    #[error("{0}")]
    NotNow(String),
    /// The request's content fails its check (a calibration plan, an
    /// assignment that cannot be used).
    #[error("{0}")]
    Invalid(String),
    /// The planner failed, or its continuation failed the daemon's re-walk.
    #[error("{0}")]
    Planner(String),
    /// The autopilot refused or did not answer (an upload, a mode, a start).
    #[error("{0}")]
    Autopilot(String),
    /// The daemon's own files could not be written.
    #[error("{0}")]
    Storage(String),
}

impl PolicyError {
    /// The HTTP status the control API answers with.
    pub fn http_status(&self) -> u16 {
        match self {
            PolicyError::NotNow(_) => 409,
            PolicyError::Invalid(_) => 422,
            PolicyError::Planner(_) | PolicyError::Storage(_) => 500,
            PolicyError::Autopilot(_) => 502,
        }
    }

    /// The same kind of failure with more said after it.
    pub fn and_then_say(self, more: &str) -> PolicyError {
        let with = |m: String| format!("{m}; {more}");
        match self {
            PolicyError::NotNow(m) => PolicyError::NotNow(with(m)),
            PolicyError::Invalid(m) => PolicyError::Invalid(with(m)),
            PolicyError::Planner(m) => PolicyError::Planner(with(m)),
            PolicyError::Autopilot(m) => PolicyError::Autopilot(with(m)),
            PolicyError::Storage(m) => PolicyError::Storage(with(m)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_has_its_status_and_keeps_it_when_more_is_said() {
        let cases = [
            (PolicyError::NotNow("not armed".into()), 409),
            (PolicyError::Invalid("outside the box".into()), 422),
            (PolicyError::Planner("no plan".into()), 500),
            (PolicyError::Autopilot("upload failed".into()), 502),
            (PolicyError::Storage("disk full".into()), 500),
        ];
        for (e, status) in cases {
            assert_eq!(e.http_status(), status);
            let more = e.clone().and_then_say("the vehicle holds position");
            assert_eq!(more.http_status(), status);
            assert_eq!(more.to_string(), format!("{e}; the vehicle holds position"));
        }
    }
}

//! The daemon's tasks in one `JoinSet`, each under its name: the first to
//! end (a panic included) is known at once, without polling, and stopping
//! waits for all of them within a bound, naming any that hang. A thread
//! (the ingest thread) joins the set through a task that ends with it.

use std::collections::HashMap;
use std::future::Future;
use std::time::Duration;
use tokio::sync::oneshot;
use tokio::task::{Id, JoinSet};

#[derive(Default)]
pub struct Tasks {
    set: JoinSet<()>,
    names: HashMap<Id, &'static str>,
}

/// Held by a thread; dropping it (the thread ended, or unwound) tells [`Tasks`].
pub struct ThreadEnd {
    _signal: oneshot::Sender<()>,
}

impl Tasks {
    pub fn spawn(&mut self, name: &'static str, task: impl Future<Output = ()> + Send + 'static) {
        let handle = self.set.spawn(task);
        self.names.insert(handle.id(), name);
    }

    /// A token for a thread to hold: the thread counts as a task that ends with it.
    pub fn thread(&mut self, name: &'static str) -> ThreadEnd {
        let (tx, rx) = oneshot::channel::<()>();
        self.spawn(name, async move {
            let _ = rx.await;
        });
        ThreadEnd { _signal: tx }
    }

    /// The name of the next task to end, and how (None when none is left).
    pub async fn next_end(&mut self) -> Option<(&'static str, Result<(), String>)> {
        let ended = self.set.join_next_with_id().await?;
        let (id, how) = match ended {
            Ok((id, ())) => (id, Ok(())),
            Err(e) => (e.id(), Err(if e.is_panic() { "panicked" } else { "was cancelled" }.into())),
        };
        Some((self.names.remove(&id).unwrap_or("unnamed task"), how))
    }

    /// Waits, at most `limit`, until every task has ended but those named in
    /// `outlasting` (threads told to stop later); returns the names of those
    /// that did not end. Whatever is left is aborted when `Tasks` is dropped.
    pub async fn stop_within(&mut self, limit: Duration, outlasting: &[&str]) -> Vec<&'static str> {
        let only_outlasting =
            |names: &HashMap<Id, &'static str>| names.values().all(|n| outlasting.contains(n));
        let wait =
            async { while !only_outlasting(&self.names) && self.next_end().await.is_some() {} };
        if tokio::time::timeout(limit, wait).await.is_ok() {
            return Vec::new();
        }
        let mut hung: Vec<&'static str> =
            self.names.values().copied().filter(|n| !outlasting.contains(n)).collect();
        hung.sort_unstable();
        hung
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn the_first_to_end_is_named_and_a_hung_one_is_reported() {
        let mut tasks = Tasks::default();
        let (go, wait) = oneshot::channel::<()>();
        tasks.spawn("quick", async {});
        tasks.spawn("waits for the signal", async move {
            let _ = wait.await;
        });
        tasks.spawn("hangs", std::future::pending());
        let end = tasks.thread("worker thread");
        assert_eq!(tasks.next_end().await, Some(("quick", Ok(()))));
        std::thread::spawn(move || drop(end)).join().expect("thread");
        assert_eq!(tasks.next_end().await, Some(("worker thread", Ok(()))));
        let _ = go.send(());
        assert_eq!(tasks.next_end().await, Some(("waits for the signal", Ok(()))));
        assert_eq!(tasks.stop_within(Duration::from_millis(50), &[]).await, vec!["hangs"]);
        // A thread told to stop later is not waited for, nor reported.
        let mut tasks = Tasks::default();
        let _later = tasks.thread("ingest");
        tasks.spawn("stops", async {});
        let t0 = std::time::Instant::now();
        assert!(tasks.stop_within(Duration::from_secs(5), &["ingest"]).await.is_empty());
        assert!(t0.elapsed() < Duration::from_secs(1));
    }

    #[tokio::test]
    async fn a_panicking_task_is_named() {
        let mut tasks = Tasks::default();
        tasks.spawn("faulty", async { panic!("a bug") });
        assert_eq!(tasks.next_end().await, Some(("faulty", Err("panicked".to_string()))));
    }
}

//! Serving the control API with limits, so idle, slow or half-open
//! connections cannot hold it (or the process's file descriptors, which the
//! autopilot link needs too):
//!
//! - at most `max_connections` at once; more are closed as they are
//!   accepted, before a byte is read;
//! - a request's headers must arrive within `headers` of the connection
//!   becoming ready for one (hyper's header timeout, which also closes
//!   idle keep-alive connections);
//! - a request body must arrive within `body` (the API's middleware);
//! - a response the client stops reading (a half-open connection) is
//!   abandoned after `write_stall` without progress;
//! - over TLS, the handshake must finish within `headers` too.

use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::Sleep;

/// The server's limits.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub max_connections: usize,
    pub headers: Duration,
    pub body: Duration,
    pub write_stall: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: 32,
            headers: Duration::from_secs(10),
            body: Duration::from_secs(15),
            write_stall: Duration::from_secs(30),
        }
    }
}

/// Serves `app` on `listener` until `stop` resolves; connections still
/// open then are asked to finish and given two seconds.
pub async fn serve(
    listener: TcpListener,
    app: axum::Router,
    limits: Limits,
    tls: Option<tokio_rustls::TlsAcceptor>,
    stop: impl std::future::Future<Output = ()>,
) {
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let (closing_tx, closing) = tokio::sync::watch::channel(false);
    let mut conns = tokio::task::JoinSet::new();
    tokio::pin!(stop);
    loop {
        let accepted = tokio::select! {
            () = &mut stop => break,
            a = listener.accept() => a,
            Some(_) = conns.join_next(), if !conns.is_empty() => continue,
        };
        let (stream, peer) = match accepted {
            Ok(x) => x,
            Err(e) => {
                // Out of descriptors or similar: wait rather than spin.
                tracing::warn!("control API: cannot accept a connection: {e}");
                tokio::time::sleep(Duration::from_millis(200)).await;
                continue;
            }
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            tracing::warn!(
                "control API: {} connections open already; closing the one from {peer}",
                limits.max_connections
            );
            continue;
        };
        let stream = Stalling::new(stream, slot, limits.write_stall);
        let app = app.clone();
        let closing = closing.clone();
        let tls = tls.clone();
        conns.spawn(async move {
            match tls {
                None => serve_one(stream, app, limits, closing, peer).await,
                Some(acceptor) => {
                    match tokio::time::timeout(limits.headers, acceptor.accept(stream)).await {
                        Ok(Ok(tls)) => serve_one(tls, app, limits, closing, peer).await,
                        Ok(Err(e)) => tracing::debug!("control API: TLS with {peer}: {e}"),
                        Err(_) => tracing::debug!(
                            "control API: TLS with {peer}: no handshake within {:?}",
                            limits.headers
                        ),
                    }
                }
            }
        });
    }
    let _ = closing_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(2), async {
        while conns.join_next().await.is_some() {}
    })
    .await;
}

/// Serves one connection (plain or TLS) until it ends or the server closes.
async fn serve_one<IO>(
    io: IO,
    app: axum::Router,
    limits: Limits,
    mut closing: tokio::sync::watch::Receiver<bool>,
    peer: std::net::SocketAddr,
) where
    IO: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let io = hyper_util::rt::TokioIo::new(io);
    let service = hyper_util::service::TowerToHyperService::new(app);
    let conn = hyper::server::conn::http1::Builder::new()
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(limits.headers)
        .serve_connection(io, service);
    tokio::pin!(conn);
    tokio::select! {
        r = conn.as_mut() => {
            if let Err(e) = r {
                tracing::debug!("control API: connection from {peer}: {e}");
            }
        }
        () = async { let _ = closing.wait_for(|c| *c).await; } => {
            conn.as_mut().graceful_shutdown();
            let _ = conn.await;
        }
    }
}

/// One accepted connection: holds its slot; a write that makes no progress
/// for `stall` fails (the client stopped reading or vanished).
struct Stalling {
    stream: TcpStream,
    _slot: OwnedSemaphorePermit,
    stall: Duration,
    /// Armed while a write is pending.
    timer: Option<Pin<Box<Sleep>>>,
}

impl Stalling {
    fn new(stream: TcpStream, slot: OwnedSemaphorePermit, stall: Duration) -> Self {
        Stalling { stream, _slot: slot, stall, timer: None }
    }

    /// After a write returned Pending: fails once it has been pending for `stall`.
    fn stalled(&mut self, cx: &mut Context<'_>) -> bool {
        let stall = self.stall;
        let timer = self.timer.get_or_insert_with(|| Box::pin(tokio::time::sleep(stall)));
        timer.as_mut().poll(cx).is_ready()
    }

    fn written<T>(&mut self, r: Poll<io::Result<T>>, cx: &mut Context<'_>) -> Poll<io::Result<T>> {
        match r {
            Poll::Pending if self.stalled(cx) => Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "the client stopped reading the response",
            ))),
            Poll::Pending => Poll::Pending,
            done => {
                self.timer = None;
                done
            }
        }
    }
}

use std::future::Future as _;

impl AsyncRead for Stalling {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for Stalling {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let r = Pin::new(&mut this.stream).poll_write(cx, data);
        this.written(r, cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let r = Pin::new(&mut this.stream).poll_write_vectored(cx, bufs);
        this.written(r, cx)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let r = Pin::new(&mut this.stream).poll_flush(cx);
        this.written(r, cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }
}

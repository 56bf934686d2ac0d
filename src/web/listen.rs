//! The server's listener: at most N connections at once (more wait in the kernel's
//! backlog), and a deadline on every request head, so clients that send half a request and
//! stop (or nothing at all) cannot hold the connections authorised users need. A connection
//! between requests (keep-alive, or a live-refresh stream the client only reads) has no
//! deadline; one that has started a request head must finish it in time.

use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::{Instant, Sleep};

/// A [`TcpListener`] with a connection cap and a request-head deadline.
pub struct CappedListener {
    inner: TcpListener,
    permits: Arc<Semaphore>,
    head_timeout: Duration,
}

impl CappedListener {
    pub fn new(inner: TcpListener, max_connections: usize, head_timeout: Duration) -> Self {
        CappedListener {
            inner,
            permits: Arc::new(Semaphore::new(max_connections.max(1))),
            head_timeout,
        }
    }
}

impl axum::serve::Listener for CappedListener {
    type Io = TimedIo;
    type Addr = std::net::SocketAddr;

    async fn accept(&mut self) -> (TimedIo, std::net::SocketAddr) {
        loop {
            let Ok(permit) = Arc::clone(&self.permits).acquire_owned().await else {
                // The semaphore is never closed; wait as for any other accept failure.
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            };
            match self.inner.accept().await {
                Ok((stream, addr)) => {
                    let _ = stream.set_nodelay(true);
                    return (TimedIo::new(stream, permit, self.head_timeout), addr);
                }
                // Out of file descriptors and the like: back off, as axum's listener does.
                Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        }
    }

    fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.inner.local_addr()
    }
}

/// A connection that must deliver each request head (up to the blank line) within the
/// deadline once it has begun, and holds its place under the cap while it lives.
pub struct TimedIo {
    inner: TcpStream,
    _permit: OwnedSemaphorePermit,
    timeout: Duration,
    /// Running while a request head is being read.
    deadline: Option<Pin<Box<Sleep>>>,
    /// How much of `\r\n\r\n` the bytes read so far end with.
    matched: usize,
    /// The current head's bytes, lower-cased (to find its Content-Length), up to a bound.
    head: Vec<u8>,
    /// Body bytes still to come after the last head: they owe no deadline.
    body_left: u64,
}

/// How much of a request head is kept to look for its Content-Length.
const HEAD_KEPT: usize = 8 * 1024;

/// The Content-Length a (lower-cased) request head declares, if any.
fn content_length(head: &[u8]) -> u64 {
    let text = String::from_utf8_lossy(head);
    text.lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0)
}

impl TimedIo {
    fn new(inner: TcpStream, permit: OwnedSemaphorePermit, timeout: Duration) -> TimedIo {
        TimedIo {
            inner,
            _permit: permit,
            timeout,
            // A new connection owes its first request head.
            deadline: Some(Box::pin(tokio::time::sleep(timeout))),
            matched: 0,
            head: Vec::new(),
            body_left: 0,
        }
    }

    /// Follows the bytes read: a head ends at `\r\n\r\n` and is followed by the body its
    /// Content-Length declares; the first byte after that begins the next head. (A chunked
    /// body's bytes count as a head, which only closes a connection left idle mid-way.)
    fn saw(&mut self, bytes: &[u8]) {
        const END: &[u8; 4] = b"\r\n\r\n";
        for &b in bytes {
            if self.body_left > 0 {
                self.body_left -= 1;
                continue;
            }
            if self.deadline.is_none() {
                self.deadline = Some(Box::pin(tokio::time::sleep_until(
                    Instant::now() + self.timeout,
                )));
            }
            if self.head.len() < HEAD_KEPT {
                self.head.push(b.to_ascii_lowercase());
            }
            self.matched = match (b == END[self.matched], b == b'\r') {
                (true, _) => self.matched + 1,
                (false, true) => 1,
                (false, false) => 0,
            };
            if self.matched == END.len() {
                self.matched = 0;
                self.deadline = None;
                self.body_left = content_length(&self.head);
                self.head.clear();
            }
        }
    }
}

impl AsyncRead for TimedIo {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        match Pin::new(&mut this.inner).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                this.saw(&buf.filled()[before..]);
                Poll::Ready(Ok(()))
            }
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => {
                if let Some(d) = this.deadline.as_mut() {
                    ready!(d.as_mut().poll(cx));
                    return Poll::Ready(Err(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        "request head not received in time",
                    )));
                }
                Poll::Pending
            }
        }
    }
}

impl AsyncWrite for TimedIo {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Connections the server can hold given its open-file limit: what is asked, less room for
/// the sessions' files and the runtime.
pub fn connection_budget(asked: usize) -> usize {
    #[cfg(unix)]
    {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes into the struct we own.
        if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } == 0 {
            let room = (lim.rlim_cur as usize).saturating_sub(64).max(16);
            return asked.min(room);
        }
    }
    asked
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_declared_body_length_is_found() {
        assert_eq!(
            content_length(b"post / http/1.1\r\ncontent-length: 42\r\nhost: x\r\n\r\n"),
            42
        );
        assert_eq!(content_length(b"get / http/1.1\r\nhost: x\r\n\r\n"), 0);
    }
}

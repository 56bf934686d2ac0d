//! The server's listener: how many connections it holds, and how long each may stay quiet.
//!
//! - At most N connections at once (more wait in the kernel's backlog). N leaves room in the
//!   open-file limit for the sessions' own files ([`Budget`]).
//! - A connection that has not yet made an authorised request is *unproven*. Unproven
//!   connections have their own, smaller budget: when a new one would exceed it, the oldest
//!   unproven one is closed. So clients without the token cannot hold the slots authorised
//!   users need, however many connections they open, and an authorised newcomer always gets
//!   in. The auth middleware proves a connection through [`Peer`].
//! - Deadlines: a request head must arrive within the head timeout once begun (a new
//!   connection owes its first head at once), its body within the same time after the head,
//!   and a kept-alive connection between requests is closed after the idle timeout. A
//!   response being prepared owes nothing (a request may wait for a training), and a
//!   response being streamed is kept alive by its own writes (live refresh sends a comment
//!   every 15 s).

use std::collections::VecDeque;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, Weak};
use std::task::{Context, Poll, ready};

use futures_util::task::AtomicWaker;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::{Instant, Sleep};

/// How many connections, and how long each may be silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Connections held at once.
    pub max_connections: usize,
    /// Of those, connections that have not made an authorised request yet.
    pub max_unproven: usize,
    /// For a request head once begun, and for its body after the head.
    pub head_timeout: Duration,
    /// For a kept-alive connection between requests.
    pub idle_timeout: Duration,
}

impl Limits {
    /// The unproven budget when none is asked for: a quarter of the connections, at least 4
    /// and always fewer than all of them, so proven connections keep room of their own.
    pub fn unproven_for(max_connections: usize) -> usize {
        (max_connections / 4)
            .max(4)
            .min(max_connections.saturating_sub(1))
            .max(1)
    }
}

/// What one connection shares with the request handlers and with the listener.
#[derive(Debug, Default)]
struct Conn {
    proven: AtomicBool,
    evicted: AtomicBool,
    /// Woken when the connection is evicted, so a read waiting for bytes ends (registered
    /// on every pending read: lock-free).
    waker: AtomicWaker,
}

impl Conn {
    fn evict(&self) {
        self.evicted.store(true, Ordering::SeqCst);
        self.waker.wake();
    }
}

/// The connection a request came on, as handlers see it (`ConnectInfo<Peer>`): the auth
/// middleware proves it once a request carries the token.
#[derive(Debug, Clone)]
pub struct Peer(Arc<Conn>);

impl Peer {
    /// This connection has made an authorised request: it no longer counts against the
    /// unproven budget and is never evicted for a newcomer.
    pub fn prove(&self) {
        self.0.proven.store(true, Ordering::SeqCst);
    }

    pub fn is_proven(&self) -> bool {
        self.0.proven.load(Ordering::SeqCst)
    }
}

impl axum::extract::connect_info::Connected<axum::serve::IncomingStream<'_, CappedListener>>
    for Peer
{
    fn connect_info(stream: axum::serve::IncomingStream<'_, CappedListener>) -> Self {
        Peer(Arc::clone(&stream.io().conn))
    }
}

/// A [`TcpListener`] with the connection budgets and deadlines of the module doc.
pub struct CappedListener {
    inner: TcpListener,
    permits: Arc<Semaphore>,
    limits: Limits,
    /// Unproven connections, oldest first (dead and proven ones are pruned as we go).
    unproven: Arc<Mutex<VecDeque<Weak<Conn>>>>,
}

impl CappedListener {
    pub fn new(inner: TcpListener, limits: Limits) -> Self {
        CappedListener {
            inner,
            permits: Arc::new(Semaphore::new(limits.max_connections.max(1))),
            limits,
            unproven: Arc::new(Mutex::new(VecDeque::new())),
        }
    }

    /// Counts `conn` as unproven, closing the oldest unproven connections beyond the budget.
    fn admit(&self, conn: &Arc<Conn>) {
        let mut q = self.unproven.lock().unwrap_or_else(|p| p.into_inner());
        q.retain(|w| {
            w.upgrade().is_some_and(|c| {
                !c.proven.load(Ordering::SeqCst) && !c.evicted.load(Ordering::SeqCst)
            })
        });
        q.push_back(Arc::downgrade(conn));
        while q.len() > self.limits.max_unproven.max(1) {
            if let Some(c) = q.pop_front().and_then(|w| w.upgrade()) {
                c.evict();
            }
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
                    let conn = Arc::new(Conn::default());
                    self.admit(&conn);
                    return (TimedIo::new(stream, permit, conn, self.limits), addr);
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

/// Where a connection is in its request/response cycle, as far as its bytes tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Reading a request head (a new connection starts here).
    Head,
    /// Reading a body of this many more bytes.
    Body(u64),
    /// Reading a chunked body, up to its closing blank line.
    Chunked,
    /// The request is read; its response has not started.
    Handling,
    /// A response has been (or is being) written; the next byte read begins a new head.
    Idle,
}

/// A connection that keeps the deadlines of the module doc and holds its place under the
/// cap while it lives.
pub struct TimedIo {
    inner: TcpStream,
    _permit: OwnedSemaphorePermit,
    conn: Arc<Conn>,
    limits: Limits,
    phase: Phase,
    /// When the current phase must end (none while handling).
    deadline: Option<Pin<Box<Sleep>>>,
    /// How much of `\r\n\r\n` the bytes read so far end with.
    matched: usize,
    /// The current head's bytes, lower-cased (to find its Content-Length), up to a bound.
    head: Vec<u8>,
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

/// Whether a (lower-cased) request head declares a chunked body.
fn chunked(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head);
    text.lines()
        .filter_map(|l| l.strip_prefix("transfer-encoding:"))
        .any(|v| v.contains("chunked"))
}

impl TimedIo {
    fn new(
        inner: TcpStream,
        permit: OwnedSemaphorePermit,
        conn: Arc<Conn>,
        limits: Limits,
    ) -> TimedIo {
        TimedIo {
            inner,
            _permit: permit,
            conn,
            limits,
            phase: Phase::Head,
            // A new connection owes its first request head.
            deadline: Some(Box::pin(tokio::time::sleep(limits.head_timeout))),
            matched: 0,
            head: Vec::new(),
        }
    }

    fn set_deadline(&mut self, after: Duration) {
        let at = Instant::now() + after;
        match self.deadline.as_mut() {
            Some(d) => d.as_mut().reset(at),
            None => self.deadline = Some(Box::pin(tokio::time::sleep_until(at))),
        }
    }

    /// Follows the bytes read through the phases.
    fn saw(&mut self, bytes: &[u8]) {
        const END: &[u8; 4] = b"\r\n\r\n";
        for &b in bytes {
            match self.phase {
                Phase::Body(n) => {
                    self.phase = if n > 1 {
                        Phase::Body(n - 1)
                    } else {
                        Phase::Handling
                    };
                    if self.phase == Phase::Handling {
                        self.deadline = None;
                    }
                    continue;
                }
                Phase::Idle | Phase::Handling => {
                    // A new head begins (a pipelined one, while handling, too).
                    self.phase = Phase::Head;
                    self.set_deadline(self.limits.head_timeout);
                }
                Phase::Head | Phase::Chunked => {}
            }
            if self.phase == Phase::Head && self.head.len() < HEAD_KEPT {
                self.head.push(b.to_ascii_lowercase());
            }
            self.matched = match (b == END[self.matched], b == b'\r') {
                (true, _) => self.matched + 1,
                (false, true) => 1,
                (false, false) => 0,
            };
            if self.matched == END.len() {
                self.matched = 0;
                self.phase = match self.phase {
                    Phase::Head if chunked(&self.head) => Phase::Chunked,
                    Phase::Head => match content_length(&self.head) {
                        0 => Phase::Handling,
                        n => Phase::Body(n),
                    },
                    // A chunked body ends with an empty chunk and a blank line.
                    _ => Phase::Handling,
                };
                self.head.clear();
                match self.phase {
                    // The body owes its bytes within the same time as a head, from now.
                    Phase::Body(_) | Phase::Chunked => self.set_deadline(self.limits.head_timeout),
                    _ => self.deadline = None,
                }
            }
        }
    }

    /// A response byte was written: the connection is now between requests (or streaming),
    /// and stays open for the idle timeout after its last write.
    fn wrote(&mut self) {
        if matches!(self.phase, Phase::Handling | Phase::Idle) {
            self.phase = Phase::Idle;
            self.set_deadline(self.limits.idle_timeout);
        }
    }

    /// A write, refused once evicted, and followed by [`TimedIo::wrote`] when bytes went.
    fn write_with(
        &mut self,
        write: impl FnOnce(Pin<&mut TcpStream>) -> Poll<std::io::Result<usize>>,
    ) -> Poll<std::io::Result<usize>> {
        if let Some(e) = self.evicted() {
            return Poll::Ready(Err(e));
        }
        let r = write(Pin::new(&mut self.inner));
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.wrote();
        }
        r
    }

    fn evicted(&self) -> Option<std::io::Error> {
        self.conn.evicted.load(Ordering::SeqCst).then(|| {
            std::io::Error::new(
                std::io::ErrorKind::ConnectionAborted,
                "closed for a newer connection (no authorised request yet)",
            )
        })
    }
}

impl AsyncRead for TimedIo {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        if let Some(e) = this.evicted() {
            return Poll::Ready(Err(e));
        }
        let before = buf.filled().len();
        match Pin::new(&mut this.inner).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                this.saw(&buf.filled()[before..]);
                Poll::Ready(Ok(()))
            }
            Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
            Poll::Pending => {
                this.conn.waker.register(cx.waker());
                // Evicted between the check above and the waker being stored.
                if let Some(e) = this.evicted() {
                    return Poll::Ready(Err(e));
                }
                if let Some(d) = this.deadline.as_mut() {
                    ready!(d.as_mut().poll(cx));
                    let what = match this.phase {
                        Phase::Idle => "connection idle too long between requests",
                        Phase::Body(_) | Phase::Chunked => "request body not received in time",
                        _ => "request head not received in time",
                    };
                    return Poll::Ready(Err(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        what,
                    )));
                }
                Poll::Pending
            }
        }
    }
}

impl AsyncWrite for TimedIo {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        self.get_mut().write_with(|io| io.poll_write(cx, buf))
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        self.get_mut()
            .write_with(|io| io.poll_write_vectored(cx, bufs))
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// How the open-file limit is shared: each open session holds 2 files (its event log and
/// its lock), each connection one, and 64 are kept for the runtime, worlds being read and
/// checkpoints being written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    pub connections: usize,
    pub open_sessions: usize,
}

/// Files each open session holds.
pub const FDS_PER_SESSION: usize = 2;
/// Files kept for everything but connections and sessions.
const FDS_KEPT: usize = 64;

impl Budget {
    /// What is asked, cut to fit `limit` open files: sessions get at most half of the room
    /// (their files are reserved whether or not they are open), connections the rest.
    pub fn fit(limit: usize, connections: usize, open_sessions: usize) -> Budget {
        let room = limit.saturating_sub(FDS_KEPT).max(32);
        let open_sessions = open_sessions.min(room / 2 / FDS_PER_SESSION).max(1);
        let connections = connections
            .min(room - open_sessions * FDS_PER_SESSION)
            .max(8);
        Budget {
            connections,
            open_sessions,
        }
    }

    /// [`Budget::fit`] under this process's open-file limit.
    pub fn here(connections: usize, open_sessions: usize) -> Budget {
        Budget::fit(open_file_limit(), connections, open_sessions)
    }
}

/// This process's soft open-file limit (a large number where it cannot be read).
pub fn open_file_limit() -> usize {
    #[cfg(unix)]
    {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes into the struct we own.
        if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } == 0 {
            return usize::try_from(lim.rlim_cur).unwrap_or(usize::MAX);
        }
    }
    1 << 20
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
        assert!(chunked(
            b"post / http/1.1\r\ntransfer-encoding: chunked\r\n\r\n"
        ));
        assert!(!chunked(b"post / http/1.1\r\ncontent-length: 3\r\n\r\n"));
    }

    #[test]
    fn sessions_files_are_reserved_before_connections() {
        // `ulimit -n 256`: 192 files of room; sessions get at most half.
        let b = Budget::fit(256, 512, 64);
        assert_eq!(b.open_sessions, 48);
        assert_eq!(b.connections, 96);
        assert!(b.connections + FDS_PER_SESSION * b.open_sessions + FDS_KEPT <= 256);
        // A large limit gives what is asked.
        assert_eq!(
            Budget::fit(20_000, 512, 64),
            Budget {
                connections: 512,
                open_sessions: 64
            }
        );
    }

    #[test]
    fn the_unproven_budget_leaves_room_for_proven_connections() {
        assert_eq!(Limits::unproven_for(512), 128);
        assert_eq!(Limits::unproven_for(8), 4);
        assert_eq!(Limits::unproven_for(2), 1);
    }
}

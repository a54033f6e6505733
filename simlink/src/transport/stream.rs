//! One stream type over TCP or a Unix socket, and the server socket of the sim side.

use super::{Endpoint, Link};
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::time::Duration;

/// Either socket type, so one `Link` serves both.
#[derive(Debug)]
pub(super) enum Stream {
    Tcp(TcpStream),
    Unix(UnixStream),
}

impl Stream {
    pub(super) fn try_clone(&self) -> io::Result<Stream> {
        Ok(match self {
            Stream::Tcp(s) => Stream::Tcp(s.try_clone()?),
            Stream::Unix(s) => Stream::Unix(s.try_clone()?),
        })
    }

    pub(super) fn set_read_timeout(&self, t: Option<Duration>) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.set_read_timeout(t),
            Stream::Unix(s) => s.set_read_timeout(t),
        }
    }

    pub(super) fn shutdown(&self) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.shutdown(std::net::Shutdown::Both),
            Stream::Unix(s) => s.shutdown(std::net::Shutdown::Both),
        }
    }
}

impl Read for Stream {
    #[inline]
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Stream::Tcp(s) => s.read(buf),
            Stream::Unix(s) => s.read(buf),
        }
    }
}

impl Write for Stream {
    #[inline]
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Stream::Tcp(s) => s.write(buf),
            Stream::Unix(s) => s.write(buf),
        }
    }

    #[inline]
    fn flush(&mut self) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.flush(),
            Stream::Unix(s) => s.flush(),
        }
    }
}

#[derive(Debug)]
enum ListenerInner {
    Tcp(TcpListener, SocketAddr),
    Unix(UnixListener, PathBuf),
}

/// A bound server socket (the sim side).
#[derive(Debug)]
pub struct Listener {
    inner: ListenerInner,
}

impl Listener {
    /// Binds. For a Unix socket a stale socket file left by a crashed run is
    /// removed first; a path that exists and is *not* a socket is an error
    /// (we never delete a user's file).
    pub fn bind(ep: &Endpoint) -> io::Result<Listener> {
        let inner = match ep {
            Endpoint::Tcp(addr) => {
                let l = TcpListener::bind(addr)?;
                let local = l.local_addr()?;
                ListenerInner::Tcp(l, local)
            }
            Endpoint::Unix(path) => {
                match std::fs::symlink_metadata(path) {
                    Ok(md) if md.file_type().is_socket() => std::fs::remove_file(path)?,
                    Ok(_) => {
                        return Err(io::Error::new(
                            io::ErrorKind::AlreadyExists,
                            format!("{} exists and is not a socket", path.display()),
                        ))
                    }
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(e) => return Err(e),
                }
                ListenerInner::Unix(UnixListener::bind(path)?, path.clone())
            }
        };
        Ok(Listener { inner })
    }

    /// Waits for one peer (or returns WouldBlock when non-blocking).
    pub fn accept(&self) -> io::Result<Link> {
        let stream = match &self.inner {
            ListenerInner::Tcp(l, _) => {
                let (s, _) = l.accept()?;
                s.set_nonblocking(false)?;
                s.set_nodelay(true)?;
                Stream::Tcp(s)
            }
            ListenerInner::Unix(l, _) => {
                let (s, _) = l.accept()?;
                s.set_nonblocking(false)?;
                Stream::Unix(s)
            }
        };
        Link::from_stream(stream)
    }

    /// The bound endpoint, with the real port when port 0 was asked for.
    pub fn local_endpoint(&self) -> Endpoint {
        match &self.inner {
            ListenerInner::Tcp(_, a) => Endpoint::Tcp(*a),
            ListenerInner::Unix(_, p) => Endpoint::Unix(p.clone()),
        }
    }

    /// Non-blocking accept, so a sim can poll for its autopilot while doing
    /// other work. Accepted links are always blocking.
    pub fn set_nonblocking(&self, nonblocking: bool) -> io::Result<()> {
        match &self.inner {
            ListenerInner::Tcp(l, _) => l.set_nonblocking(nonblocking),
            ListenerInner::Unix(l, _) => l.set_nonblocking(nonblocking),
        }
    }
}

impl Drop for Listener {
    /// Removes the Unix socket file (established links are unaffected), so
    /// runs don't leave sockets behind in /tmp.
    fn drop(&mut self) {
        if let ListenerInner::Unix(_, p) = &self.inner {
            let _ = std::fs::remove_file(p);
        }
    }
}

//! MAVLink over UDP, PX4's SITL port layout: the `ByteLink` of the simulated board.
//!
//! Each link is one socket bound to a fixed local port. It sends to a default peer until someone
//! talks to it, then replies to the sender of a datagram that held a complete, CRC-valid frame
//! (the tick says so through [`ByteLink::accept_sender`]): QGroundControl listens on 14550,
//! MAVSDK on 14540+i, and either may be started before or after the vehicle. Like PX4, which
//! locks onto the first partner it hears, a peer that keeps talking keeps the link: another
//! address takes it over only after the peer has been silent for the link's hold time (a ground
//! station restarted on a new port gets the link back after that). Stray bytes, a lone `0xFD`
//! or a flood from another port never take it (issue 11).

use std::io::ErrorKind as IoKind;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use plumb_hal::{ByteLink, ErrorKind};

/// Largest datagram read \[bytes\] (a UDP datagram; several MAVLink frames may share one).
pub const MAX_DATAGRAM: usize = 2048;

/// How long a silent peer keeps the link by default: a peer is lost after 4–5 missed 1 Hz
/// heartbeats (reliability notes §5).
pub const DEFAULT_PEER_HOLD: Duration = Duration::from_secs(5);

/// One UDP link.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    peer: SocketAddr,
    /// Sender of the last datagram read.
    last_from: Option<SocketAddr>,
    /// The last datagram held a valid frame: its replies go back to its sender.
    last_valid: bool,
    /// When the peer last sent a valid frame (None: the default peer, never heard).
    peer_heard: Option<Instant>,
    /// How long a silent peer keeps the link.
    hold: Duration,
    /// Datagrams received.
    pub rx_datagrams: u64,
    /// Datagrams that could not be sent (no listener yet is normal: ICMP refusals).
    pub tx_errors: u64,
}

/// Receive buffer asked of the kernel for each link \[bytes\] (the kernel may cap it).
pub const RECV_BUFFER_BYTES: usize = 4 << 20;

impl UdpLink {
    /// Bind `local` and send to `default_peer` until a peer talks.
    pub fn bind(local: SocketAddr, default_peer: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        // A flood from other addresses must not fill the kernel's queue between two ticks and
        // drop the ground station's datagrams there, before the per-sender shares can act.
        #[cfg(unix)]
        {
            use nix::sys::socket::{setsockopt, sockopt::RcvBuf};
            // Best effort: the kernel caps it at net.core.rmem_max.
            let _ = setsockopt(&socket, RcvBuf, &RECV_BUFFER_BYTES);
        }
        Ok(Self {
            socket,
            peer: default_peer,
            last_from: None,
            last_valid: false,
            peer_heard: None,
            hold: DEFAULT_PEER_HOLD,
            rx_datagrams: 0,
            tx_errors: 0,
        })
    }

    /// Set how long a silent peer keeps the link (wall time: a peer's heartbeats follow its own
    /// clock, not the simulation's speed).
    pub fn with_peer_hold(mut self, hold: Duration) -> Self {
        self.hold = hold;
        self
    }

    /// The local address (useful with port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Where replies go now.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }
}

impl ByteLink for UdpLink {
    type Error = ErrorKind;

    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        match self.socket.recv_from(buf) {
            Ok((n, from)) => {
                // The replies move only in accept_sender, once the stack found a valid frame.
                self.last_from = Some(from);
                self.last_valid = false;
                self.rx_datagrams += 1;
                Ok(n)
            }
            Err(e) if e.kind() == IoKind::WouldBlock => Ok(0),
            // A refused earlier send shows up here on Linux; it is not a receive failure.
            Err(e) if e.kind() == IoKind::ConnectionRefused || e.kind() == IoKind::ConnectionReset => Ok(0),
            Err(_) => Err(ErrorKind::Bus),
        }
    }

    fn accept_sender(&mut self) {
        let Some(from) = self.last_from else { return };
        self.last_valid = true;
        let now = Instant::now();
        let silent = self.peer_heard.is_none_or(|t| now.duration_since(t) >= self.hold);
        if from == self.peer || silent {
            self.peer = from;
            self.peer_heard = Some(now);
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<usize, ErrorKind> {
        self.send_to(bytes, self.peer)
    }

    /// To the sender of the last datagram if it held a valid frame, else to the peer: another
    /// sender's replies go to it, never to the ground station that holds the link (issue 11).
    fn reply(&mut self, bytes: &[u8]) -> Result<usize, ErrorKind> {
        let to = self.last_from.filter(|_| self.last_valid).unwrap_or(self.peer);
        self.send_to(bytes, to)
    }
}

impl UdpLink {
    fn send_to(&mut self, bytes: &[u8], to: SocketAddr) -> Result<usize, ErrorKind> {
        match self.socket.send_to(bytes, to) {
            Ok(n) => Ok(n),
            Err(_) => {
                // Nobody listening yet: the frame is dropped, like a radio with no ground station.
                self.tx_errors += 1;
                Ok(bytes.len())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_go_to_the_sender_of_a_valid_frame_and_a_talking_peer_keeps_the_link() {
        let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let mut link = UdpLink::bind(any, "127.0.0.1:9".parse().unwrap()).unwrap();
        let recv = |link: &mut UdpLink| {
            let mut buf = [0u8; MAX_DATAGRAM];
            for _ in 0..1000 {
                let n = link.read(&mut buf).unwrap();
                if n > 0 {
                    return buf[..n].to_vec();
                }
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            Vec::new()
        };
        let gcs = UdpSocket::bind(any).unwrap();
        let stranger = UdpSocket::bind(any).unwrap();
        let default = link.peer();
        // Issue 11.2: a lone 0xFD took the link. Only the stack's verdict moves it.
        gcs.send_to(b"\xFD", link.local_addr().unwrap()).unwrap();
        assert_eq!(recv(&mut link), b"\xFD");
        assert_eq!(link.peer(), default, "a lone start marker took the link");
        gcs.send_to(b"\xFDframe", link.local_addr().unwrap()).unwrap();
        assert_eq!(recv(&mut link), b"\xFDframe");
        link.accept_sender();
        assert_eq!(link.peer(), gcs.local_addr().unwrap());
        stranger.send_to(b"hello", link.local_addr().unwrap()).unwrap();
        assert_eq!(recv(&mut link), b"hello");
        assert_eq!(link.peer(), gcs.local_addr().unwrap(), "stray bytes took the link");
        // A valid frame from another port while the peer talks: the peer keeps the link.
        stranger.send_to(b"\xFDvalid", link.local_addr().unwrap()).unwrap();
        assert_eq!(recv(&mut link), b"\xFDvalid");
        link.accept_sender();
        assert_eq!(link.peer(), gcs.local_addr().unwrap(), "another sender took a live link");
        link.write(b"back").unwrap();
        let mut buf = [0u8; 16];
        let (m, _) = gcs.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..m], b"back");
    }

    #[test]
    fn a_silent_peer_loses_the_link_after_its_hold_time() {
        let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let mut link = UdpLink::bind(any, "127.0.0.1:9".parse().unwrap())
            .unwrap()
            .with_peer_hold(Duration::from_millis(50));
        let (a, b) = (UdpSocket::bind(any).unwrap(), UdpSocket::bind(any).unwrap());
        let mut buf = [0u8; MAX_DATAGRAM];
        let mut read_one = |link: &mut UdpLink| {
            for _ in 0..1000 {
                if link.read(&mut buf).unwrap() > 0 {
                    return;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            panic!("nothing received");
        };
        a.send_to(b"\xFDa", link.local_addr().unwrap()).unwrap();
        read_one(&mut link);
        link.accept_sender();
        assert_eq!(link.peer(), a.local_addr().unwrap());
        std::thread::sleep(Duration::from_millis(80));
        b.send_to(b"\xFDb", link.local_addr().unwrap()).unwrap();
        read_one(&mut link);
        link.accept_sender();
        assert_eq!(link.peer(), b.local_addr().unwrap());
    }
}

//! MAVLink over UDP, PX4's SITL port layout: the `ByteLink` of the simulated board.
//!
//! Each link is one socket bound to a fixed local port. It sends to a default peer until someone
//! talks to it, then replies to whoever talked last (as PX4 does): QGroundControl listens on
//! 14550, MAVSDK on 14540+i, and either may be started before or after the vehicle.

use std::io::ErrorKind as IoKind;
use std::net::{SocketAddr, UdpSocket};

use plumb_hal::{ByteLink, ErrorKind};

/// Largest datagram read \[bytes\] (a UDP datagram; several MAVLink frames may share one).
pub const MAX_DATAGRAM: usize = 2048;

/// One UDP link.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    peer: SocketAddr,
    /// Datagrams received.
    pub rx_datagrams: u64,
    /// Datagrams that could not be sent (no listener yet is normal: ICMP refusals).
    pub tx_errors: u64,
}

impl UdpLink {
    /// Bind `local` and send to `default_peer` until a peer talks.
    pub fn bind(local: SocketAddr, default_peer: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, peer: default_peer, rx_datagrams: 0, tx_errors: 0 })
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
                // Only a datagram that starts like MAVLink (v2 0xFD or v1 0xFE) redirects the
                // replies: stray bytes from anywhere must not take the link from the ground station.
                if matches!(buf.first(), Some(0xFD | 0xFE)) && n > 0 {
                    self.peer = from;
                }
                self.rx_datagrams += 1;
                Ok(n)
            }
            Err(e) if e.kind() == IoKind::WouldBlock => Ok(0),
            // A refused earlier send shows up here on Linux; it is not a receive failure.
            Err(e) if e.kind() == IoKind::ConnectionRefused || e.kind() == IoKind::ConnectionReset => Ok(0),
            Err(_) => Err(ErrorKind::Bus),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<usize, ErrorKind> {
        match self.socket.send_to(bytes, self.peer) {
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
    fn replies_go_to_whoever_last_sent_mavlink_and_stray_bytes_do_not_redirect() {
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
        gcs.send_to(b"\xFDframe", link.local_addr().unwrap()).unwrap();
        assert_eq!(recv(&mut link), b"\xFDframe");
        assert_eq!(link.peer(), gcs.local_addr().unwrap());
        stranger.send_to(b"hello", link.local_addr().unwrap()).unwrap();
        assert_eq!(recv(&mut link), b"hello");
        assert_eq!(link.peer(), gcs.local_addr().unwrap(), "stray bytes took the link");
        link.write(b"back").unwrap();
        let mut buf = [0u8; 16];
        let (m, _) = gcs.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..m], b"back");
    }
}

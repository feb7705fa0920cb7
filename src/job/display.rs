//! Live preview: each pass's image streamed to a running tev (`render --display-server
//! HOST:PORT`), in tev's IPC protocol as its sources define it (`include/tev/Ipc.h`,
//! `src/Ipc.cpp` in Tom94/tev): TCP packets of a little-endian `u32` total size, a type byte
//! and the payload; strings end with a NUL. The render creates its image once (`CreateImage`,
//! type 4: grab focus, name, width, height, channel count, channel names), then after every
//! pass sends it in tiles of 128x128 pixels (`UpdateImageV3`, type 6: grab focus, name,
//! channel count, names, x, y, width, height, per channel an `i64` offset and stride into the
//! tile's interleaved floats, then the floats), as pbrt-v4's `--display-server` does.
//!
//! A viewer that is not there, or that goes away, costs the render nothing but one line: the
//! render goes on, and says so once.

use anyhow::{Result, bail};
use glam::Vec3;
use std::io::Write;
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

const CREATE_IMAGE: u8 = 4;
const UPDATE_IMAGE_V3: u8 = 6;
const TILE: usize = 128;
const CHANNELS: [&str; 3] = ["R", "G", "B"];
/// How long a connection or a write may take before the viewer counts as gone.
const PATIENCE: Duration = Duration::from_secs(2);

/// A `HOST:PORT` address as typed (`--display-server`): checked for its form now, resolved
/// when a render connects.
pub fn parse_address(text: &str) -> std::result::Result<String, String> {
    let ok = text
        .rsplit_once(':')
        .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0));
    if ok {
        Ok(text.to_string())
    } else {
        Err(format!(
            "'{text}': expected HOST:PORT, e.g. 127.0.0.1:14158 (tev's default)"
        ))
    }
}

/// One packet: its size, its type, its payload.
struct Packet(Vec<u8>);

impl Packet {
    fn new(kind: u8) -> Packet {
        Packet(vec![0, 0, 0, 0, kind])
    }
    fn bool(mut self, v: bool) -> Packet {
        self.0.push(v as u8);
        self
    }
    fn str(mut self, s: &str) -> Packet {
        self.0.extend(s.bytes().filter(|b| *b != 0));
        self.0.push(0);
        self
    }
    fn i32(mut self, v: i32) -> Packet {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn i64(mut self, v: i64) -> Packet {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f32s(mut self, values: &[f32]) -> Packet {
        for v in values {
            self.0.extend(v.to_le_bytes());
        }
        self
    }
    fn bytes(mut self) -> Vec<u8> {
        let n = self.0.len() as u32;
        self.0[..4].copy_from_slice(&n.to_le_bytes());
        self.0
    }
}

/// The preview of one image in a viewer, while it is there.
pub struct Display {
    address: String,
    name: String,
    width: usize,
    height: usize,
    stream: Option<TcpStream>,
}

impl Display {
    /// Connects to the viewer at `address` and creates the image `name` there; without a
    /// viewer, a display that does nothing, and the sentence that says so. Fails only if the
    /// address names no host at all.
    pub fn open(
        address: &str,
        name: &str,
        width: u32,
        height: u32,
    ) -> Result<(Display, Option<String>)> {
        let resolved: Vec<SocketAddr> = match address.to_socket_addrs() {
            Ok(a) => a.collect(),
            Err(e) => bail!("--display-server {address}: {e}"),
        };
        let mut display = Display {
            address: address.to_string(),
            name: name.to_string(),
            width: width as usize,
            height: height as usize,
            stream: None,
        };
        let connected = resolved
            .iter()
            .find_map(|a| TcpStream::connect_timeout(a, PATIENCE).ok());
        let Some(stream) = connected else {
            let said = format!(
                "display server {address}: no viewer answers (start tev there); rendering \
                 without the preview"
            );
            return Ok((display, Some(said)));
        };
        let _ = stream.set_write_timeout(Some(PATIENCE));
        let _ = stream.set_nodelay(true);
        display.stream = Some(stream);
        let mut create = Packet::new(CREATE_IMAGE)
            .bool(true)
            .str(name)
            .i32(width as i32)
            .i32(height as i32)
            .i32(CHANNELS.len() as i32);
        for c in CHANNELS {
            create = create.str(c);
        }
        let said = display.send(create.bytes());
        Ok((display, said))
    }

    /// Sends the image (`width * height` pixels, rows from the top), tile by tile; if the
    /// viewer went away, the sentence that says so (once).
    pub fn update(&mut self, rgb: &[Vec3]) -> Option<String> {
        for y0 in (0..self.height).step_by(TILE) {
            for x0 in (0..self.width).step_by(TILE) {
                self.stream.as_ref()?;
                let (w, h) = (TILE.min(self.width - x0), TILE.min(self.height - y0));
                let mut values = Vec::with_capacity(w * h * 3);
                for y in y0..y0 + h {
                    for p in &rgb[y * self.width + x0..y * self.width + x0 + w] {
                        values.extend(p.to_array());
                    }
                }
                let mut packet = Packet::new(UPDATE_IMAGE_V3)
                    .bool(false)
                    .str(&self.name)
                    .i32(CHANNELS.len() as i32);
                for c in CHANNELS {
                    packet = packet.str(c);
                }
                packet = packet
                    .i32(x0 as i32)
                    .i32(y0 as i32)
                    .i32(w as i32)
                    .i32(h as i32);
                for c in 0..CHANNELS.len() {
                    packet = packet.i64(c as i64);
                }
                for _ in CHANNELS {
                    packet = packet.i64(CHANNELS.len() as i64);
                }
                if let Some(said) = self.send(packet.f32s(&values).bytes()) {
                    return Some(said);
                }
            }
        }
        None
    }

    /// Writes a packet; a viewer gone away is forgotten, with the sentence that says so.
    fn send(&mut self, bytes: Vec<u8>) -> Option<String> {
        let stream = self.stream.as_mut()?;
        let e = stream.write_all(&bytes).err()?;
        self.stream = None;
        Some(format!(
            "display server {}: the viewer went away ({e}); rendering on without the preview",
            self.address
        ))
    }
}

//! Live preview: a render streams its passes to a receiver that decodes tev's IPC protocol
//! (as tev's `src/Ipc.cpp` reads it), and the last image the receiver holds is the EXR's;
//! without a viewer, or when it goes away, the render goes on and says so once.

mod common;

use common::*;
use nulltrack::files::image::RgbImage;
use std::io::Read;
use std::net::TcpListener;

/// What the receiver saw: the image's name and size, its channels, every packet's type, and
/// the pixels as the updates left them (RGB, rows from the top).
#[derive(Default, Debug)]
struct Received {
    name: String,
    size: (usize, usize),
    channels: Vec<String>,
    kinds: Vec<u8>,
    rgb: Vec<[f32; 3]>,
}

/// A reader of one packet's payload, as tev's `IStream`.
struct Payload<'a>(&'a [u8]);

impl Payload<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        a
    }
    fn u8(&mut self) -> u8 {
        self.take(1)[0]
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn i64(&mut self) -> i64 {
        i64::from_le_bytes(self.take(8).try_into().unwrap())
    }
    fn str(&mut self) -> String {
        let end = self.0.iter().position(|b| *b == 0).unwrap();
        let s = String::from_utf8(self.0[..end].to_vec()).unwrap();
        self.take(end + 1);
        s
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take(4).try_into().unwrap())
    }
}

/// Accepts one connection and decodes its packets until it closes (or, with `hang_up`, after
/// that many packets).
fn receive(listener: TcpListener, hang_up: Option<usize>) -> Received {
    let (mut stream, _) = listener.accept().unwrap();
    let mut got = Received::default();
    loop {
        let mut size = [0u8; 4];
        if stream.read_exact(&mut size).is_err() {
            return got;
        }
        let n = u32::from_le_bytes(size) as usize;
        let mut body = vec![0u8; n - 4];
        stream.read_exact(&mut body).unwrap();
        let mut p = Payload(&body);
        let kind = p.u8();
        got.kinds.push(kind);
        let _grab_focus = p.u8();
        let name = p.str();
        match kind {
            // CreateImage: width, height, channel count, names.
            4 => {
                got.name = name;
                let (w, h) = (p.i32() as usize, p.i32() as usize);
                got.size = (w, h);
                let c = p.i32();
                got.channels = (0..c).map(|_| p.str()).collect();
                got.rgb = vec![[f32::NAN; 3]; w * h];
            }
            // UpdateImageV3: channel count, names, x, y, width, height, offsets, strides,
            // floats.
            6 => {
                assert_eq!(name, got.name);
                let c = p.i32() as usize;
                let names: Vec<String> = (0..c).map(|_| p.str()).collect();
                let (x, y, w, h) = (p.i32(), p.i32(), p.i32(), p.i32());
                let offsets: Vec<i64> = (0..c).map(|_| p.i64()).collect();
                let strides: Vec<i64> = (0..c).map(|_| p.i64()).collect();
                let mut floats = Vec::new();
                while !p.0.is_empty() {
                    floats.push(p.f32());
                }
                for i in 0..(w * h) as usize {
                    let (px, py) = (x as usize + i % w as usize, y as usize + i / w as usize);
                    for (k, n) in names.iter().enumerate() {
                        let ch = ["R", "G", "B"].iter().position(|c| c == n).unwrap();
                        let at = (offsets[k] + i as i64 * strides[k]) as usize;
                        got.rgb[py * got.size.0 + px][ch] = floats[at];
                    }
                }
            }
            other => panic!("packet type {other}"),
        }
        if hang_up.is_some_and(|n| got.kinds.len() >= n) {
            return got;
        }
    }
}

/// Renders the default scene at 150x140 (two tiles by two), 3 passes of 1 spp, with `extra`.
fn render(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let scene = scene("plume_detail.toml");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--res",
        "150x140",
        "--spp",
        "3",
        "--pass-spp",
        "1",
        "--no-png",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    nulltrack(&args)
}

#[test]
fn a_render_streams_its_passes_to_tev_and_the_last_image_is_the_exr() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("preview.exr");
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let address = listener.local_addr().unwrap().to_string();
    let viewer = std::thread::spawn(move || receive(listener, None));
    let run = render(&out, &["--display-server", &address]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let got = viewer.join().unwrap();
    assert_eq!(got.name, "preview.exr");
    assert_eq!(got.size, (150, 140));
    assert_eq!(got.channels, ["R", "G", "B"]);
    // One CreateImage, then per pass 4 tiles.
    assert_eq!(got.kinds[0], 4);
    assert_eq!(got.kinds.len(), 1 + 3 * 4, "{:?}", got.kinds);
    let exr = RgbImage::read_exr(&out).unwrap();
    for (i, (a, b)) in got.rgb.iter().zip(&exr.rgb).enumerate() {
        assert_eq!(*a, b.to_array(), "pixel {i}");
    }
}

#[test]
fn a_missing_or_vanishing_viewer_leaves_the_render_going_and_is_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("alone.exr");
    // Nobody listens at a port just freed.
    let free = TcpListener::bind("127.0.0.1:0").unwrap();
    let address = free.local_addr().unwrap().to_string();
    drop(free);
    let run = render(&out, &["--display-server", &address]);
    let said = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{said}");
    assert_eq!(said.matches("no viewer answers").count(), 1, "{said}");
    assert!(out.exists());
    // A viewer that hangs up after the image and one tile.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let address = listener.local_addr().unwrap().to_string();
    let viewer = std::thread::spawn(move || receive(listener, Some(2)));
    let run = render(&out, &["--display-server", &address]);
    viewer.join().unwrap();
    let said = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{said}");
    assert_eq!(said.matches("went away").count(), 1, "{said}");
    // A malformed address is refused by name before anything renders (a usage error: 2).
    for bad in ["localhost", ":14158", "host:0", "host:99999", "host:x"] {
        let run = render(&out, &["--display-server", bad]);
        let said = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{bad}: {said}");
        assert!(
            said.contains("--display-server") && said.contains("HOST:PORT"),
            "{said}"
        );
    }
}

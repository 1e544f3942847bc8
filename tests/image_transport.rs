//! The image topic: a frame is written in place into a loaned shared-memory sample and read by
//! the subscriber where it was written (no user-space copy of the payload).

use smsnav_msgs::topics::ImagesTopic;
use smsnav_msgs::{Header, ImageFrameHeader, Source};
use smsnav_runtime::domain::{IpcDomain, RunId};
use smsnav_runtime::{Consumer, Producer, Received};
use std::time::{Duration, Instant};

/// The file and the offset in it that virtual address `addr` of this process maps.
fn mapping_of(addr: usize) -> Option<(String, usize)> {
    let maps = std::fs::read_to_string("/proc/self/maps").ok()?;
    maps.lines().find_map(|l| {
        let mut f = l.split_whitespace();
        let (range, _perms, offset) = (f.next()?, f.next()?, f.next()?);
        let path = f.nth(2).unwrap_or("").to_string();
        let (a, b) = range.split_once('-')?;
        let (a, b) = (
            usize::from_str_radix(a, 16).ok()?,
            usize::from_str_radix(b, 16).ok()?,
        );
        let offset = usize::from_str_radix(offset, 16).ok()?;
        (a <= addr && addr < b).then(|| (path, offset + addr - a))
    })
}

fn frame() -> ImageFrameHeader {
    ImageFrameHeader {
        header: Header::new(Source::Camera, 0, 1_000_000_000),
        width: [1920, 1920],
        height: [1200, 1200],
        camera_mask: 0b11,
        delivered_mask: 0b11,
        exposure_s: [0.002; 2],
        electrons_per_dn: [40.0; 2],
    }
}

/// Setup: one node publishing and subscribing the image topic in a private IPC domain. The
/// producer renders a 4.6 MB two-camera frame straight into its loaned sample. Expected: the
/// bytes the subscriber reads lie in a mapping of the same `/dev/shm` file, at the same offset
/// in it, as the bytes the producer wrote (the sample was handed over, not copied), and they
/// are the written ones; the run leaves nothing in `/dev/shm`.
#[test]
fn an_image_is_read_where_it_was_written_in_shared_memory() {
    let id = RunId::new("imgzc").unwrap();
    let base = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("image-transport");
    let domain = IpcDomain::with_root_base(&id, &base).unwrap();
    let _ = domain.remove();
    {
        let node = domain.create_node("render").unwrap();
        let producer = Producer::<ImagesTopic>::create(&node).unwrap();
        let consumer = Consumer::<ImagesTopic>::create(&node).unwrap();
        producer.connect_late_subscribers().unwrap();
        let header = frame();
        let len = header.payload_len();
        assert_eq!(len, 2 * 1920 * 1200);
        let written = producer
            .send_in_place(&header, len, |buf| {
                for (k, b) in buf.iter_mut().enumerate() {
                    *b = (k % 251) as u8;
                }
                mapping_of(buf.as_ptr() as usize)
            })
            .unwrap()
            .expect("the loan is mapped");
        let t0 = Instant::now();
        let sample = loop {
            match consumer.try_recv().unwrap() {
                Some(Received::Valid(s)) => break s,
                Some(Received::Invalid(e)) => panic!("{e}"),
                None => {
                    assert!(t0.elapsed() < Duration::from_secs(5), "no frame arrived");
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        };
        let (h, bytes) = Consumer::<ImagesTopic>::parts(&sample);
        assert_eq!(*h, header);
        let read = mapping_of(bytes.as_ptr() as usize).expect("the sample is mapped");
        assert!(
            written.0.starts_with("/dev/shm/") && written.0.contains(&domain.prefix()),
            "written into {written:?}"
        );
        assert_eq!(read, written, "read where it was written");
        assert!(bytes.iter().enumerate().all(|(k, b)| *b == (k % 251) as u8));
    }
    domain.remove().unwrap();
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(&domain.prefix()))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

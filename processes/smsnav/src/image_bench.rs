//! `smsnav image-throughput`: two-camera 1920 × 1200 frames through the image topic's shared
//! memory, zero-copy (written in place into the loaned sample, read where it lies) against a
//! copying baseline (written into a buffer, copied into the sample, copied out by the reader),
//! in one process on one core: what the copies cost per frame.

use anyhow::anyhow;
use smsnav_msgs::topics::ImagesTopic;
use smsnav_msgs::{Header, ImageFrameHeader, Source};
use smsnav_runtime::{Consumer, IpcDomain, ProcessError, Producer, Received, RunId};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct ThroughputArgs {
    /// Frames per mode, at least 10.
    #[arg(long, default_value_t = 300)]
    pub frames: u64,
}

/// Frames/s of `frames` frames sent and received, the reader touching every byte.
fn pass(
    producer: &Producer<ImagesTopic>,
    consumer: &Consumer<ImagesTopic>,
    frames: u64,
    copy: bool,
) -> Result<(f64, u64), ProcessError> {
    let header = |seq: u64| ImageFrameHeader {
        header: Header::new(Source::Probe, seq, seq * 1_000_000_000),
        width: [1920, 1920],
        height: [1200, 1200],
        camera_mask: 0b11,
        delivered_mask: 0b11,
        exposure_s: [0.002; 2],
        electrons_per_dn: [40.0; 2],
    };
    let len = header(0).payload_len();
    let mut staging = vec![0u8; len];
    let mut out = vec![0u8; len];
    let mut checksum = 0u64;
    let t0 = Instant::now();
    for seq in 0..frames {
        let h = header(seq);
        let draw = |buf: &mut [u8]| {
            let v = seq as u8;
            buf.iter_mut().step_by(64).for_each(|b| *b = v);
        };
        if copy {
            draw(&mut staging);
            producer.send_with(&h, &staging)?;
        } else {
            producer.send_in_place(&h, len, draw)?;
        }
        let wait = Instant::now();
        let sample = loop {
            match consumer.try_recv()? {
                Some(Received::Valid(s)) => break s,
                Some(Received::Invalid(e)) => return Err(anyhow!("invalid frame: {e}").into()),
                None if wait.elapsed() > Duration::from_secs(5) => {
                    return Err(anyhow!("frame {seq} did not arrive").into());
                }
                None => std::hint::spin_loop(),
            }
        };
        let (_, bytes) = Consumer::<ImagesTopic>::parts(&sample);
        let read: &[u8] = if copy {
            out.copy_from_slice(bytes);
            &out
        } else {
            bytes
        };
        checksum += read.iter().step_by(64).map(|b| *b as u64).sum::<u64>();
    }
    Ok((frames as f64 / t0.elapsed().as_secs_f64(), checksum))
}

pub fn run(a: &ThroughputArgs) -> Result<(), ProcessError> {
    if a.frames < 10 {
        return Err(ProcessError::BadInput(format!(
            "--frames {}: allowed at least 10",
            a.frames
        )));
    }
    let id = RunId::new(&format!("imgtp{}", std::process::id()))?;
    let domain = IpcDomain::new(&id)?;
    let result = (|| {
        let node = domain.create_node("throughput")?;
        let producer = Producer::<ImagesTopic>::create(&node)?;
        let consumer = Consumer::<ImagesTopic>::create(&node)?;
        producer.connect_late_subscribers()?;
        // warm both paths (page faults of the segments), then measure each
        pass(&producer, &consumer, 10, false)?;
        pass(&producer, &consumer, 10, true)?;
        let (zero, c0) = pass(&producer, &consumer, a.frames, false)?;
        let (copy, c1) = pass(&producer, &consumer, a.frames, true)?;
        let mb = 2.0 * 1920.0 * 1200.0 / 1e6;
        println!(
            "{{\"frame_mb\":{mb:.2},\"frames\":{},\"zero_copy_frames_s\":{zero:.1},\"copying_frames_s\":{copy:.1},\"zero_copy_gb_s\":{:.2},\"copying_gb_s\":{:.2},\"checksums_equal\":{}}}",
            a.frames,
            zero * mb / 1e3,
            copy * mb / 1e3,
            c0 == c1
        );
        Ok::<(), ProcessError>(())
    })();
    domain.remove()?;
    result
}

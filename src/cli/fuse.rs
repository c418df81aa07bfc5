//! `deskrange fuse`: every cell's `/<cell>/detections` — live over Zenoh, or from the cells'
//! MCAP recordings, through the one [`Fuser`] — into one fused stream: JSON lines, MCAP, Rerun
//! (the cells' objects and the fused tracks) and (live) `/<fused cell>/detections` over Zenoh.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use clap::Args;

use crate::fuse::hands::{FusedHand, HandFuser, HandsFrame};
use crate::fuse::mcap_in::read_recording_with_hands;
use crate::fuse::output::{detections_array, hand_rows, hands_array, rows};
use crate::fuse::{CellFrame, FuseConfig, FusedFrame, Fuser};
use crate::rerun_log::fused_worker::{FusedItem, FusedLogWorker};
use crate::sinks::ros2::{Detection3DArray, RosMessage as _};

/// `deskrange fuse`.
#[derive(Debug, Args)]
pub struct FuseArgs {
    /// The cells' recordings (`live|solve|detect --mcap FILE --cell NAME`): fuse them offline.
    #[arg(long, num_args = 1.., conflicts_with_all = ["zenoh_connect", "cells"])]
    pub from_mcap: Vec<PathBuf>,
    /// Join the Zenoh router here (e.g. `tcp/192.168.1.10:7447`); repeat for several.
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh_connect: Vec<String>,
    /// Zenoh's own JSON5 configuration (TLS, authentication, endpoints), as `zenohd` and
    /// rmw_zenoh read it; `--zenoh-connect` adds to its endpoints.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// The cells to subscribe to, by name (`/<cell>/detections`), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub cells: Vec<String>,
    /// The fused stream's cell name: `/<cell>/detections`.
    #[arg(long, default_value = "fused")]
    pub cell: String,
    /// The robot's `ROS_DOMAIN_ID`.
    #[arg(long, default_value_t = 0)]
    pub ros_domain_id: u32,
    /// The fused rows, JSON lines (`-` or absent: standard output).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Record the fused stream to this MCAP file (`/<cell>/detections`).
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// `header.frame_id` of the fused messages (the shared world's, or `[robot] frame`).
    #[arg(long, default_value = crate::sinks::ros2::WORLD_FRAME_ID)]
    pub frame_id: String,
    /// A cell silent for longer than this (seconds of capture time) is left out until it sends
    /// again.
    #[arg(long, default_value_t = 0.5)]
    pub cell_timeout: f64,
    /// A fused track no cell has seen for longer than this (seconds of capture time) is
    /// dropped; an object seen again after it gets a new id.
    #[arg(long, default_value_t = 1.0)]
    pub track_memory: f64,
    /// Live: stop after this many seconds (0: until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    pub seconds: f64,
    /// Live: stop after this many fused frames (0: no limit).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// Offline: the cells' clocks. `motion` estimates each cell's offset from its moving objects
    /// against the cell with the most frames (within ±2 s; a cell whose objects do not move
    /// enough keeps its stamps, and the summary says so); `none` takes the stamps as they are.
    /// Live, the offsets come from rmw_zenoh's publish timestamps.
    #[arg(long, value_parser = ["motion", "none"], default_value = "motion")]
    pub clock_offsets: String,
    /// Log every cell's objects and the fused tracks (points, ±2σ ellipsoids) to Rerun: `spawn`,
    /// `connect[=URL]` or `save=PATH.rrd`; from recordings, each cell's camera (frustum, and its
    /// frames when recorded with `--mcap-images`) and one image view per cell.
    #[arg(long, value_name = "spawn|connect[=URL]|save=PATH")]
    pub rerun: Option<crate::rerun_log::RerunTarget>,
}

/// The fused stream recorded as MCAP (ros2 profile, cdr).
struct FusedMcap {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channel: u16,
    hands_channel: u16,
    sequence: u32,
}

impl FusedMcap {
    fn create(path: &Path, cell: &str) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("deskrange ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .with_context(|| path.display().to_string())?;
        let schema = writer.add_schema(
            Detection3DArray::TYPE_NAME,
            "ros2msg",
            Detection3DArray::schema().as_bytes(),
        )?;
        let channel = writer.add_channel(
            schema,
            &format!("/{cell}/detections"),
            "cdr",
            &BTreeMap::new(),
        )?;
        let hands_channel =
            writer.add_channel(schema, &format!("/{cell}/hands"), "cdr", &BTreeMap::new())?;
        Ok(Self {
            path: path.to_owned(),
            writer,
            channel,
            hands_channel,
            sequence: 0,
        })
    }

    fn write(&mut self, array: &Detection3DArray) -> Result<()> {
        self.write_to(self.channel, array)
    }

    fn write_to(&mut self, channel_id: u16, array: &Detection3DArray) -> Result<()> {
        let t_ns = array.header.stamp.as_unix_ns();
        self.sequence = self.sequence.wrapping_add(1);
        let data = array.to_cdr()?;
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                &data,
            )
            .with_context(|| self.path.display().to_string())
    }

    fn finish(mut self) -> Result<()> {
        self.writer
            .finish()
            .with_context(|| self.path.display().to_string())?;
        Ok(())
    }
}

/// Where the fused frames go, and what the run counted.
struct Outputs {
    rows: Box<dyn std::io::Write + Send>,
    mcap: Option<FusedMcap>,
    frame_id: String,
    first_stamp_s: Option<f64>,
    fused_frames: u64,
    rows_written: u64,
    ids: std::collections::BTreeSet<u64>,
    hand_ids: std::collections::BTreeSet<u64>,
    seen_by_many: u64,
    rerun: Option<FusedLogWorker>,
}

impl Outputs {
    /// A cell's frame as it came (Rerun's `world/cells/<cell>`).
    fn cell(&mut self, f: &CellFrame) -> Result<()> {
        if let Some(r) = self.rerun.as_mut() {
            r.log(FusedItem::Cell(f.clone()))?;
        }
        Ok(())
    }

    /// A fused frame as the robot gets it.
    fn array(&self, f: &FusedFrame) -> Detection3DArray {
        detections_array(f, Some(&self.frame_id))
    }

    /// A fused frame to the rows, MCAP and Rerun (after `array` went out).
    fn frame(&mut self, f: &FusedFrame, array: &Detection3DArray) -> Result<()> {
        let first = *self.first_stamp_s.get_or_insert(f.stamp_s);
        for row in rows(f, first) {
            serde_json::to_writer(&mut self.rows, &row)?;
            self.rows.write_all(b"\n")?;
            self.rows_written += 1;
            self.ids.insert(row.track_id);
            self.seen_by_many += u64::from(row.cells.len() > 1);
        }
        if let Some(m) = self.mcap.as_mut() {
            m.write(array)?;
        }
        if let Some(r) = self.rerun.as_mut() {
            r.log(FusedItem::Fused(f.clone()))?;
        }
        self.fused_frames += 1;
        Ok(())
    }

    /// A fused hands frame: its rows (label `hand`) and `/<cell>/hands` in the MCAP file; the
    /// array, for Zenoh.
    fn hands(&mut self, f: &FusedFrame, hands: &[FusedHand]) -> Result<Detection3DArray> {
        let first = *self.first_stamp_s.get_or_insert(f.stamp_s);
        for row in hand_rows(f, hands, first) {
            serde_json::to_writer(&mut self.rows, &row)?;
            self.rows.write_all(b"\n")?;
            self.rows_written += 1;
            self.hand_ids.insert(row.track_id);
        }
        let array = hands_array(f, hands, Some(&self.frame_id));
        if let Some(m) = self.mcap.as_mut() {
            m.write_to(m.hands_channel, &array)?;
        }
        Ok(array)
    }

    fn finish(mut self) -> Result<String> {
        self.rows.flush()?;
        if let Some(m) = self.mcap.take() {
            m.finish()?;
        }
        if let Some(r) = self.rerun.take() {
            r.finish()?;
        }
        Ok(format!(
            "{} fused frames, {} rows ({} objects seen by more than one cell), {} fused tracks, \
             {} fused hands",
            self.fused_frames,
            self.rows_written,
            self.seen_by_many,
            self.ids.len(),
            self.hand_ids.len()
        ))
    }
}

/// `deskrange fuse`.
pub(super) fn run(args: &FuseArgs) -> Result<()> {
    for (flag, value) in [
        ("--cell-timeout", args.cell_timeout),
        ("--track-memory", args.track_memory),
    ] {
        if !(value > 0.0 && value.is_finite()) {
            bail!("{flag} must be a positive number of seconds, got {value}");
        }
    }
    crate::sinks::rmw_zenoh::validate_topic(&format!("/{}/detections", args.cell))
        .with_context(|| format!("--cell {:?}", args.cell))?;
    let config = FuseConfig {
        cell_timeout_s: args.cell_timeout,
        track_memory_s: args.track_memory,
        ..FuseConfig::default()
    };
    let outputs = Outputs {
        rows: super::open_output(args.output.as_deref())?,
        mcap: args
            .mcap
            .as_deref()
            .map(|p| FusedMcap::create(p, &args.cell))
            .transpose()?,
        frame_id: args.frame_id.clone(),
        first_stamp_s: None,
        fused_frames: 0,
        rows_written: 0,
        ids: Default::default(),
        hand_ids: Default::default(),
        seen_by_many: 0,
        // From recordings, opened once their cells and cameras are read.
        rerun: args
            .rerun
            .as_ref()
            .filter(|_| args.from_mcap.is_empty())
            .map(|t| {
                eprintln!("logging to Rerun: {t}");
                FusedLogWorker::spawn(crate::rerun_log::fused::FusedLogger::start(
                    t,
                    true,
                    &args.cells,
                )?)
            })
            .transpose()?,
    };
    if !args.from_mcap.is_empty() {
        return from_recordings(args, config, outputs);
    }
    if args.cells.is_empty() {
        bail!("give --from-mcap A.mcap B.mcap …, or --cells a,b with --zenoh-connect");
    }
    live(args, config, outputs)
}

/// Offline: every recording's frames merged in stamp order through the fuser.
fn from_recordings(args: &FuseArgs, config: FuseConfig, mut outputs: Outputs) -> Result<()> {
    let mut frames: Vec<CellFrame> = Vec::new();
    let mut hands: Vec<HandsFrame> = Vec::new();
    let mut per_cell: BTreeMap<String, usize> = BTreeMap::new();
    for path in &args.from_mcap {
        let (got, got_hands) = read_recording_with_hands(path)?;
        for f in &got {
            *per_cell.entry(f.cell.clone()).or_default() += 1;
        }
        frames.extend(got);
        hands.extend(got_hands);
    }
    if per_cell.len() < 2 {
        eprintln!(
            "warning: only one cell ({}) in the recordings: nothing to fuse it with",
            per_cell.keys().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    frames.sort_by(|a, b| a.stamp_s.total_cmp(&b.stamp_s));
    let offsets = if args.clock_offsets == "motion" {
        shift_clocks_by_motion(&mut frames, &per_cell)
    } else {
        BTreeMap::new()
    };
    // A cell's hands (and its images) are on its clock too.
    for h in &mut hands {
        h.frame.stamp_s += offsets.get(&h.frame.cell).copied().unwrap_or(0.0);
    }
    if let Some(target) = &args.rerun {
        eprintln!("logging to Rerun: {target}");
        let cells: Vec<String> = per_cell.keys().cloned().collect();
        outputs.rerun = Some(FusedLogWorker::spawn(rerun_with_cameras(
            target,
            &cells,
            &args.from_mcap,
            frames.first().map(|f| f.stamp_s),
            &offsets,
        )?)?);
    }
    hands.sort_by(|a, b| a.frame.stamp_s.total_cmp(&b.frame.stamp_s));
    // Frames with one stamp (captured together) go in together; each cell's hands after the
    // objects of their stamp (a hand holds an object the objects' fuser already has).
    let mut fuser = Fuser::new(config);
    let mut hand_fuser = HandFuser::new(config);
    let mut hands = hands.into_iter().peekable();
    let mut frames = frames.into_iter().peekable();
    while let Some(first) = frames.next() {
        let stamp = first.stamp_s.to_bits();
        let mut batch = vec![first];
        while let Some(next) = frames.next_if(|f| f.stamp_s.to_bits() == stamp) {
            batch.push(next);
        }
        for f in &batch {
            outputs.cell(f)?;
        }
        if let Some(out) = fuser.push_all(batch) {
            let array = outputs.array(&out);
            outputs.frame(&out, &array)?;
        }
        let next_objects = frames.peek().map_or(f64::INFINITY, |f| f.stamp_s);
        while let Some(h) = hands.next_if(|h| h.frame.stamp_s < next_objects) {
            if let Some((frame, fused)) = hand_fuser.push(h, &fuser) {
                outputs.hands(&frame, &fused)?;
            }
        }
    }
    let cells: Vec<String> = per_cell.iter().map(|(c, n)| format!("{c}: {n}")).collect();
    let summary = outputs.finish()?;
    eprintln!("cell frames read ({}); {summary}", cells.join(", "));
    Ok(())
}

/// `fuse --from-mcap … --rerun`'s logger: the layout for `cells`, then every recording's cameras
/// (frusta) and recorded frames, each frame at its stamp moved by its cell's clock offset.
fn rerun_with_cameras(
    target: &crate::rerun_log::RerunTarget,
    cells: &[String],
    recordings: &[std::path::PathBuf],
    first_stamp_s: Option<f64>,
    offsets: &BTreeMap<String, f64>,
) -> Result<crate::rerun_log::fused::FusedLogger> {
    let mut r = crate::rerun_log::fused::FusedLogger::start(target, false, cells)?;
    if let Some(first) = first_stamp_s {
        r.set_time_origin(first);
    }
    let (mut cameras, mut images) = (0usize, 0usize);
    for path in recordings {
        let (found, frames) = crate::fuse::cameras::read_cameras(path, true)?;
        for c in &found {
            r.log_camera(c)?;
            cameras += usize::from(c.world_from_camera.is_some() && c.pinhole.is_some());
        }
        for image in &frames {
            let shift = offsets.get(&image.cell).copied().unwrap_or(0.0);
            r.log_image(image, image.stamp_s + shift)?;
        }
        images += frames.len();
    }
    eprintln!(
        "Rerun: {cameras} of {} cameras placed (camera_info and /tf_static), {images} recorded frames",
        cells.len()
    );
    Ok(r)
}

/// Each cell's stamps moved onto the reference cell's clock (the one with the most frames) by
/// the offset its objects' motion gives ([`estimate_offset`]), and the offsets said.
fn shift_clocks_by_motion(
    frames: &mut [CellFrame],
    per_cell: &BTreeMap<String, usize>,
) -> BTreeMap<String, f64> {
    use crate::fuse::clock::{ClockEstimate, estimate_offset};
    let Some(reference) = per_cell
        .iter()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
        .map(|(c, _)| c.clone())
    else {
        return BTreeMap::new();
    };
    let mut offsets = BTreeMap::new();
    let of = |cell: &str, frames: &[CellFrame]| -> Vec<CellFrame> {
        frames.iter().filter(|f| f.cell == cell).cloned().collect()
    };
    let reference_frames = of(&reference, frames);
    let mut said = Vec::new();
    for cell in per_cell.keys().filter(|c| **c != reference) {
        match estimate_offset(&reference_frames, &of(cell, frames), MAX_CLOCK_OFFSET_S) {
            ClockEstimate::Offset {
                offset_s, matched, ..
            } => {
                for f in frames.iter_mut().filter(|f| f.cell == *cell) {
                    f.stamp_s += offset_s;
                }
                offsets.insert(cell.clone(), offset_s);
                said.push(format!("{cell} {offset_s:+.4} s ({matched} readings)"));
            }
            ClockEstimate::Unobservable { .. } => said.push(format!(
                "{cell} not measurable (its objects do not move enough beside {reference}'s): \
                 its stamps as they are"
            )),
        }
    }
    if !said.is_empty() {
        eprintln!(
            "clock offsets from the motion, against {reference}: {}",
            said.join("; ")
        );
    }
    frames.sort_by(|a, b| a.stamp_s.total_cmp(&b.stamp_s));
    offsets
}

/// The largest clock offset `--clock-offsets motion` searches for, seconds.
pub const MAX_CLOCK_OFFSET_S: f64 = 2.0;

/// Live: a subscriber per cell on the router, the fused frames published as `/<cell>/detections`.
fn live(args: &FuseArgs, config: FuseConfig, mut outputs: Outputs) -> Result<()> {
    use crate::fuse::live_in::Received;
    use crate::sinks::type_hash::DETECTION_3D_ARRAY;
    use crate::sinks::zenoh_pub::{ZenohConfig, ZenohPublisher};
    let node = format!(
        "deskrange_fuse_{}",
        args.cell.replace(|c: char| !c.is_ascii_alphanumeric(), "_")
    );
    let mut zc = ZenohConfig::new(&node, args.zenoh_connect.clone());
    zc.domain_id = args.ros_domain_id;
    zc.config_file = args.zenoh_config.clone();
    let where_ = super::zenoh_args::describe_join(&zc);
    let mut publisher = ZenohPublisher::open(zc).context(where_)?;
    let topic = format!("/{}/detections", args.cell);
    let handle = publisher.declare(
        &topic,
        DETECTION_3D_ARRAY.dds_type_name,
        DETECTION_3D_ARRAY.type_hash,
    )?;
    let hands_topic = format!("/{}/hands", args.cell);
    let hands_handle = publisher.declare(
        &hands_topic,
        DETECTION_3D_ARRAY.dds_type_name,
        DETECTION_3D_ARRAY.type_hash,
    )?;
    for cell in &args.cells {
        crate::sinks::rmw_zenoh::validate_topic(&format!("/{cell}/detections"))
            .with_context(|| format!("--cells: {cell:?}"))?;
    }
    let mut streams = crate::fuse::live_in::CellStreams::subscribe(
        &publisher,
        args.ros_domain_id,
        &args.cells,
        true,
    )?;
    // With Rerun, the cells' cameras (their frusta) as their latched topics give them.
    let cameras = outputs
        .rerun
        .is_some()
        .then(|| {
            crate::fuse::live_cameras::CameraWatch::start(
                &publisher,
                args.ros_domain_id,
                &args.cells,
            )
        })
        .transpose()?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("installing the Ctrl-C / SIGTERM handler")?;
    }
    eprintln!(
        "fusing {} into {topic} ({} subscribers); Ctrl-C to stop",
        args.cells.join(", "),
        streams.subscriptions()
    );
    let started = Instant::now();
    let mut fuser = Fuser::new(config);
    let mut hand_fuser = HandFuser::new(config);
    let mut latencies_ms: Vec<f64> = Vec::new();
    let mut bad = 0usize;
    let (mut images_logged, mut images_skipped) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed)
        && (args.seconds <= 0.0 || started.elapsed().as_secs_f64() < args.seconds)
        && (args.frames == 0 || outputs.fused_frames < args.frames)
    {
        if let (Some(watch), Some(r)) = (&cameras, outputs.rerun.as_mut()) {
            for camera in watch.take_new() {
                r.log(FusedItem::Camera(camera))?;
            }
            let (images, skipped) = watch.take_images();
            images_logged += images.len() as u64;
            for image in images {
                // On this machine's clock, as the cell's objects are.
                let stamp_s = image.stamp_s + streams.offset_s(&image.cell);
                r.log(FusedItem::Image(image, stamp_s))?;
            }
            images_skipped = skipped;
        }
        let Some((message, received)) = streams.next(Duration::from_millis(100)) else {
            continue;
        };
        let frame = match message {
            Received::Detections(f) => f,
            Received::Hands(h) => {
                if let Some((frame, fused)) = hand_fuser.push(h, &fuser) {
                    let array = outputs.hands(&frame, &fused)?;
                    publisher.publish(
                        &hands_handle,
                        &array.to_cdr()?,
                        crate::sinks::zenoh_pub::now_unix_ns(),
                    )?;
                }
                continue;
            }
            Received::Bad { topic, error } => {
                bad += 1;
                eprintln!("{topic}: a message that does not decode ({error}): skipped");
                continue;
            }
        };
        outputs.cell(&frame)?;
        // The robot's stream first; the recordings and the viewer after it.
        if let Some(out) = fuser.push(frame) {
            let array = outputs.array(&out);
            publisher.publish(
                &handle,
                &array.to_cdr()?,
                crate::sinks::zenoh_pub::now_unix_ns(),
            )?;
            latencies_ms.push(1e3 * received.elapsed().as_secs_f64());
            outputs.frame(&out, &array)?;
        }
    }
    let offsets: Vec<String> = streams
        .offsets()
        .map(|(c, o)| format!("{c} {o:+.3} s"))
        .collect();
    drop(streams);
    drop(cameras);
    publisher.close()?;
    if outputs.rerun.is_some() {
        eprintln!(
            "Rerun: {images_logged} of the cells' frames (/<cell>/image_raw/compressed, from cells \
             run with --zenoh-images), {images_skipped} skipped for a newer one"
        );
    }
    let summary = outputs.finish()?;
    latencies_ms.sort_by(f64::total_cmp);
    let p = |q: f64| {
        latencies_ms
            .get(((latencies_ms.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    eprintln!(
        "{summary}; {bad} undecodable messages skipped; fusing took p50 {:.2} ms, p95 {:.2} ms \
         (receipt of the pacing cell's frame to the fused frame published); the cells' clocks \
         against this one (from rmw_zenoh's publish timestamps: the least receipt − publish time \
         of the last 300 samples, so the network's own delay is in it): {}",
        p(0.5),
        p(0.95),
        if offsets.is_empty() {
            "none stamped".to_owned()
        } else {
            offsets.join(", ")
        }
    );
    Ok(())
}

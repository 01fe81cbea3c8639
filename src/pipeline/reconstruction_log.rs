//! A reconstruction as an MCAP log: `/reconstruction/attitude` (the average) and `/tf`
//! at every sample, the forward, backward and bias streams decimated, the residuals, and
//! the `reconstruction`, `calibration` and `instrument` records.
//!
//! [`write_reconstruction`] runs [`reconstruct`] in three stages: the calling thread
//! reads and filters a batch (on the pool) while an encoder thread turns the previous
//! batch's reconstructions into JSON blocks and a writer thread frames and compresses
//! them into the file. The queues between are bounded (one batch of reconstructions, a
//! few blocks), so memory does not grow with the flight, and the writing of one batch
//! overlaps the reading and filtering of the next.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::filter::{BiasModel, Reconstruction};
use crate::io::instrument::BiasModelKind;
use crate::io::messages::{AttitudeEstimateMsg, FrameTransformMsg, GyroBiasMsg, ResidualMsg};
use crate::io::metadata::{self, Record, format_array, format_f64, gyro_box_key};
use crate::io::topics;
use crate::io::writer::{Channel, WriterOptions};
use crate::io::{LogWriter, Provenance};
use crate::model::time::Timestamp;
use crate::pipeline::config::{CameraChoice, ResolvedBox};
use crate::pipeline::flight::Flight;
use crate::pipeline::reconstruct::{ReconstructOptions, Summary, reconstruct};

/// Reconstructs `flight` into the log `output` (written whole or not at all): what
/// `gyrostar reconstruct` does. `started` is when the command began.
pub fn write_reconstruction(
    flight: &Flight,
    options: &ReconstructOptions,
    output: &Path,
    started: Instant,
) -> Result<Summary> {
    let config = &options.config;
    let inputs_used = [flight.path()]
        .into_iter()
        .chain(options.config_path.as_deref())
        .collect::<Vec<_>>();
    let config_json = serde_json::to_string_pretty(config).map_err(|e| Error::Config {
        field: "config".into(),
        reason: e.to_string(),
    })?;
    let provenance = Provenance::from_env(config_json, None);
    let writer_options = WriterOptions {
        zstd_level: config.output.zstd_level,
        // Compressed on the writer thread below. zstd's own workers did not overlap
        // anything: a 4 MB chunk is less than one of their 8 MB jobs at level 3, so the
        // writing waited for each chunk's one job (and copied the data to it).
        compression_threads: 0,
        ..WriterOptions::default()
    };
    let mut out = LogWriter::create_with(output, &inputs_used, provenance, writer_options)?;
    let writer = ReconstructionWriter::new(&mut out, config.output.tf_interval_s)?;
    let mut encoder = writer.encoder();
    let batch = rayon::current_num_threads().max(1);
    let stopped = || Error::io(output, std::io::Error::other("the writer stopped"));
    let mut waited_s = 0.0;
    let run = std::thread::scope(|scope| {
        let (sender, reconstructions) = std::sync::mpsc::sync_channel::<Reconstruction>(batch);
        let (block_sender, blocks) =
            std::sync::mpsc::sync_channel::<EncodedBlock>(WRITE_QUEUE_BLOCKS);
        // Written blocks go back to the encoder to be filled again (no fresh pages).
        let (recycle, recycled) = std::sync::mpsc::channel::<EncodedBlock>();
        let mut writer = writer;
        let encoding = scope.spawn(move || -> Result<()> {
            for r in reconstructions {
                encoder.encode(&r, &mut || recycled.try_recv().ok(), &mut |block| {
                    block_sender.send(block).map_err(|_| stopped())
                })?;
            }
            Ok(())
        });
        let writing = scope.spawn(move || -> Result<()> {
            for block in blocks {
                writer.write_block(&block)?;
                let _ = recycle.send(block);
            }
            Ok(())
        });
        let produced = reconstruct(flight, options, started, &mut |r| {
            sender.send(r).map_err(|_| stopped())
        });
        drop(sender);
        let waiting = Instant::now();
        let join = |thread: std::thread::ScopedJoinHandle<'_, Result<()>>| match thread.join() {
            Ok(result) => result,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        let encoded = join(encoding);
        let written = join(writing);
        waited_s = waiting.elapsed().as_secs_f64();
        // The writer's own error first, then the encoder's: a failed send only says that
        // the next stage stopped. The unfinished output is discarded.
        written.and(encoded).and(produced)
    })?;
    let mut summary = run.summary;
    summary.timing.write_s += waited_s;
    let writing = Instant::now();
    let mut record = reconstruction_record(
        &run.resolved,
        flight.path(),
        options.camera,
        summary.solutions,
    );
    record.insert("samples".into(), summary.samples.to_string());
    record.insert(
        "segment_length_s".into(),
        format_f64(run.filter_config.segment_length_s),
    );
    record.insert("overlap_s".into(), format_f64(run.filter_config.overlap_s));
    record.insert(
        SOLUTION_SIGMA_SCALE_KEY.into(),
        format_f64(run.filter_config.solution_sigma_scale),
    );
    if let Some((second, fusion)) = &run.second {
        record.insert("gyro_box".into(), "both".into());
        record.extend(box_keys(second));
        record.insert(
            FUSED_WHITE_KEY.into(),
            format_f64(fusion.model.white_noise_rad_s_per_sqrt_hz[0]),
        );
        record.insert(
            "fusion.camera_from_virtual".into(),
            format_array(fusion.camera_from_virtual.transpose().as_slice()),
        );
        record.insert(
            "fusion.weight_a".into(),
            format_array(fusion.weight_a.transpose().as_slice()),
        );
        record.insert(
            "one_box_samples".into(),
            summary.one_box_samples.to_string(),
        );
    }
    for (id, white) in &run.white_levels {
        let Some(white) = white else { continue };
        let id = *id;
        record.insert(
            gyro_box_key(id, MEASURED_WHITE_KEY),
            format_array(&white.density_rad_s_per_sqrt_hz),
        );
        record.insert(
            gyro_box_key(id, "measured_white_noise_band_hz"),
            format_array(&[white.band_hz.0, white.band_hz.1]),
        );
        record.insert(
            gyro_box_key(id, "measured_white_noise_segments"),
            white.segments.to_string(),
        );
    }
    out.metadata(RECONSTRUCTION_RECORD, &record)?;
    if let Some(report) = &config.calibration {
        let mut record = report.record();
        if let Some(alignment) = &config.camera_alignment_calibration {
            alignment.add_to(&mut record);
        }
        out.metadata(metadata::CALIBRATION, &record)?;
    }
    if !flight.instrument_record().is_empty() {
        out.metadata(metadata::INSTRUMENT, flight.instrument_record())?;
    }
    out.finish()?;
    summary.timing.write_s += writing.elapsed().as_secs_f64();
    summary.timing.total_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// The record `reconstruct` writes its settings and measurements into.
pub const RECONSTRUCTION_RECORD: &str = "reconstruction";

/// The `reconstruction` record's key of the scale the filter put on every solution's σ's
/// (1 unless `--fit noise` fitted one).
pub const SOLUTION_SIGMA_SCALE_KEY: &str = "solution_sigma_scale";

/// The `reconstruction` record's key (under `gyro_box.X.`) of the white densities measured
/// from the box's own readings ([`crate::calib::white_level`]), rad/s/√Hz per gyro.
pub const MEASURED_WHITE_KEY: &str = "measured_white_noise_rad_s_per_sqrt_hz";

/// The `reconstruction` record's key of the white density of the two boxes combined
/// (each virtual gyro's, rad/s/√Hz; [`crate::filter::fusion`]), with `--gyro-box both`.
pub const FUSED_WHITE_KEY: &str = "fused_white_noise_rad_s_per_sqrt_hz";

/// The `reconstruction` record: which inputs, angles, gains and lag were used.
fn reconstruction_record(
    resolved: &ResolvedBox,
    input: &Path,
    camera: CameraChoice,
    solutions: usize,
) -> Record {
    let mut r = Record::new();
    r.insert("input".into(), input.display().to_string());
    r.insert("gyro_box".into(), resolved.gyro_box.letter().into());
    r.insert(
        "cameras".into(),
        match camera {
            CameraChoice::Zero => "0".into(),
            CameraChoice::One => "1".into(),
            CameraChoice::Both => "0,1".into(),
        },
    );
    r.insert("solutions".into(), solutions.to_string());
    r.extend(box_keys(resolved));
    r
}

/// A box's model as the filter ran it, under `gyro_box.X.`.
fn box_keys(resolved: &ResolvedBox) -> Record {
    let mut r = Record::new();
    let id = resolved.gyro_box;
    r.insert(
        gyro_box_key(id, "misalignment_rad"),
        format_array(&resolved.geometry.misalignment.to_array()),
    );
    r.insert(
        gyro_box_key(id, "rotation_rad"),
        format_array(&resolved.geometry.rotation.to_array()),
    );
    r.insert(gyro_box_key(id, "gains"), format_array(&resolved.gains));
    r.insert(
        gyro_box_key(id, "readout_lag_s"),
        format_f64(resolved.readout_lag_s),
    );
    r.insert(
        gyro_box_key(id, "white_noise_rad_s_per_sqrt_hz"),
        format_f64(resolved.white_noise_rad_s_per_sqrt_hz),
    );
    r.insert(
        gyro_box_key(id, "bias_model"),
        resolved.bias_kind.name().into(),
    );
    if let BiasModel::RandomWalk {
        sigma_rad_s_per_sqrt_s,
    } = resolved.bias_model
    {
        r.insert(
            gyro_box_key(id, "bias_random_walk_rad_s_per_sqrt_s"),
            format_f64(sigma_rad_s_per_sqrt_s),
        );
    }
    if resolved.bias_kind == BiasModelKind::PowerLaw {
        for (key, value) in [
            ("bias_f_knee_hz", resolved.bias_f_knee_hz),
            ("bias_alpha", resolved.bias_alpha),
        ] {
            if let Some(value) = value {
                r.insert(gyro_box_key(id, key), format_f64(value));
            }
        }
    }
    r
}

fn estimate_msg(e: &crate::filter::Estimate) -> AttitudeEstimateMsg {
    AttitudeEstimateMsg {
        ra_rad: e.attitude.ra_rad,
        dec_rad: e.attitude.dec_rad,
        roll_rad: e.attitude.roll_rad,
        sigma_ra_rad: e.sigma_ra_rad,
        sigma_dec_rad: e.sigma_dec_rad,
        sigma_roll_rad: e.sigma_roll_rad,
    }
}

/// Averaged samples per encoded block (a block is ~3 MB of JSON).
const BLOCK_SAMPLES: usize = 1 << 14;

/// Blocks queued between the encoding and the writer thread (bounds the memory).
const WRITE_QUEUE_BLOCKS: usize = 8;

/// The output channel a pre-encoded message goes to.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Slot {
    Averaged,
    Tf,
    Forward,
    Backward,
    Bias,
    Residuals,
}

/// Messages encoded ahead of writing, in write order: their JSON back to back, and for
/// each its channel, log time (= publish time) and where its bytes end.
pub struct EncodedBlock {
    bytes: Vec<u8>,
    entries: Vec<(Slot, Timestamp, usize)>,
}

impl EncodedBlock {
    fn with_capacity(messages: usize) -> Self {
        EncodedBlock {
            bytes: Vec::with_capacity(messages * 200),
            entries: Vec::with_capacity(messages),
        }
    }

    fn push<M: crate::io::WireMessage>(&mut self, slot: Slot, t: Timestamp, m: &M) -> Result<()> {
        crate::io::writer::encode(&mut self.bytes, t, m)?;
        self.entries.push((slot, t, self.bytes.len()));
        Ok(())
    }
}

/// Encodes reconstructions into [`EncodedBlock`]s for a [`ReconstructionWriter`] (on
/// another thread than the writing): the averaged stream (and `/tf`) in blocks, the
/// decimated streams after it.
#[derive(Clone, Debug)]
pub struct ReconstructionEncoder {
    /// `/tf` every this many seconds.
    tf_interval_s: f64,
    /// `/tf` every this many samples: the interval over the log's own median sample
    /// interval, set from the first reconstruction encoded.
    tf_every: Option<usize>,
    samples: usize,
}

impl ReconstructionEncoder {
    /// Encodes one (segment's) reconstruction — call in time order — handing the blocks to
    /// `sink` in write order: per channel, the order and sequence numbers of writing the
    /// messages one by one.
    /// `spare` may hand back written blocks to fill again.
    pub fn encode(
        &mut self,
        r: &Reconstruction,
        spare: &mut dyn FnMut() -> Option<EncodedBlock>,
        sink: &mut dyn FnMut(EncodedBlock) -> Result<()>,
    ) -> Result<()> {
        let mut block = || {
            let mut b = spare().unwrap_or_else(|| EncodedBlock::with_capacity(BLOCK_SAMPLES));
            b.bytes.clear();
            b.entries.clear();
            b
        };
        let tf_every = match self.tf_every {
            Some(every) => every,
            None => {
                let every = samples_per_interval(&r.averaged, self.tf_interval_s);
                if !r.averaged.is_empty() {
                    self.tf_every = Some(every);
                }
                every
            }
        };
        for (b, samples) in r.averaged.chunks(BLOCK_SAMPLES).enumerate() {
            let mut out = block();
            self.encode_averaged(
                &mut out,
                samples,
                self.samples + b * BLOCK_SAMPLES,
                tf_every,
            )?;
            sink(out)?;
        }
        self.samples += r.averaged.len();
        let mut tail = block();
        for e in &r.forward {
            tail.push(Slot::Forward, e.t, &estimate_msg(e))?;
        }
        for e in &r.backward {
            tail.push(Slot::Backward, e.t, &estimate_msg(e))?;
        }
        let backward_by_time: BTreeMap<Timestamp, &crate::filter::BiasEstimate> =
            r.bias_backward.iter().map(|b| (b.t, b)).collect();
        for f in &r.bias_forward {
            let Some(b) = backward_by_time.get(&f.t) else {
                continue;
            };
            let msg = GyroBiasMsg {
                forward_rad_s: f.bias_rad_s.into(),
                forward_sigma_rad_s: f.sigma_rad_s.into(),
                backward_rad_s: b.bias_rad_s.into(),
                backward_sigma_rad_s: b.sigma_rad_s.into(),
            };
            tail.push(Slot::Bias, f.t, &msg)?;
        }
        for res in &r.residuals {
            tail.push(Slot::Residuals, res.t, &residual_msg(res))?;
        }
        sink(tail)
    }

    /// The averaged messages of `block`, whose first is sample `first` of the flight,
    /// with a `/tf` message at every `tf_every`-th sample.
    fn encode_averaged(
        &self,
        out: &mut EncodedBlock,
        block: &[crate::filter::Estimate],
        first: usize,
        tf_every: usize,
    ) -> Result<()> {
        for (i, e) in block.iter().enumerate() {
            out.push(Slot::Averaged, e.t, &estimate_msg(e))?;
            if (first + i).is_multiple_of(tf_every) {
                let msg = FrameTransformMsg::equatorial(e.t, "camera", &e.attitude);
                out.push(Slot::Tf, e.t, &msg)?;
            }
        }
        Ok(())
    }
}

/// How many samples of `estimates` make `interval_s`, at their median spacing (at least
/// one): the log's own rate, jittered or not.
fn samples_per_interval(estimates: &[crate::filter::Estimate], interval_s: f64) -> usize {
    let mut spacings_ns: Vec<u64> = estimates
        .windows(2)
        .map(|w| w[1].t.0.saturating_sub(w[0].t.0))
        .filter(|&d| d > 0)
        .collect();
    if spacings_ns.is_empty() {
        return 1;
    }
    let middle = spacings_ns.len() / 2;
    let median_s = *spacings_ns.select_nth_unstable(middle).1 as f64 * 1e-9;
    ((interval_s / median_s).round() as usize).max(1)
}

fn residual_msg(res: &crate::filter::Residual) -> ResidualMsg {
    let f = |g: fn(&crate::filter::SkyInnovation) -> f64| res.fwd.as_ref().map(g);
    let b = |g: fn(&crate::filter::SkyInnovation) -> f64| res.bwd.as_ref().map(g);
    ResidualMsg {
        camera: res.camera,
        dt_prev_s: res.dt_prev_s,
        dt_next_s: res.dt_next_s,
        rejected: res.rejected,
        fwd_ddec_rad: f(|i| i.ddec_rad),
        fwd_dxdec_rad: f(|i| i.dxdec_rad),
        fwd_droll_rad: f(|i| i.droll_rad),
        fwd_sigma_ddec_rad: f(|i| i.sigma_ddec_rad),
        fwd_sigma_dxdec_rad: f(|i| i.sigma_dxdec_rad),
        fwd_sigma_droll_rad: f(|i| i.sigma_droll_rad),
        bwd_ddec_rad: b(|i| i.ddec_rad),
        bwd_dxdec_rad: b(|i| i.dxdec_rad),
        bwd_droll_rad: b(|i| i.droll_rad),
        bwd_sigma_ddec_rad: b(|i| i.sigma_ddec_rad),
        bwd_sigma_dxdec_rad: b(|i| i.sigma_dxdec_rad),
        bwd_sigma_droll_rad: b(|i| i.sigma_droll_rad),
    }
}

/// The output channels of a reconstruction, written a segment at a time.
pub struct ReconstructionWriter<'a> {
    out: &'a mut LogWriter,
    encoder: ReconstructionEncoder,
    averaged: Channel<AttitudeEstimateMsg>,
    tf: Channel<FrameTransformMsg>,
    forward: Channel<AttitudeEstimateMsg>,
    backward: Channel<AttitudeEstimateMsg>,
    bias: Channel<GyroBiasMsg>,
    residuals: Channel<ResidualMsg>,
}

impl<'a> ReconstructionWriter<'a> {
    /// Adds the channels to `out`.
    pub fn new(out: &'a mut LogWriter, tf_interval_s: f64) -> Result<Self> {
        Ok(ReconstructionWriter {
            averaged: out.channel(topics::RECONSTRUCTION_ATTITUDE)?,
            tf: out.channel(topics::TF)?,
            forward: out.channel(topics::RECONSTRUCTION_FORWARD)?,
            backward: out.channel(topics::RECONSTRUCTION_BACKWARD)?,
            bias: out.channel(topics::RECONSTRUCTION_GYRO_BIAS)?,
            residuals: out.channel(topics::RECONSTRUCTION_RESIDUALS)?,
            encoder: ReconstructionEncoder {
                tf_interval_s,
                tf_every: None,
                samples: 0,
            },
            out,
        })
    }

    /// An encoder for this writer, for encoding on other threads: its blocks go to
    /// [`write_block`](Self::write_block) in the order made. Do not mix with
    /// [`write`](Self::write).
    pub fn encoder(&self) -> ReconstructionEncoder {
        self.encoder.clone()
    }

    /// Writes one (segment's) reconstruction; call in time order.
    pub fn write(&mut self, r: &Reconstruction) -> Result<()> {
        let mut encoder = self.encoder.clone();
        let mut blocks = Vec::new();
        encoder.encode(r, &mut || None, &mut |b| {
            blocks.push(b);
            Ok(())
        })?;
        self.encoder = encoder;
        blocks.iter().try_for_each(|b| self.write_block(b))
    }

    /// Writes a block from [`encoder`](Self::encoder)'s encoding.
    pub fn write_block(&mut self, block: &EncodedBlock) -> Result<()> {
        let out = &mut *self.out;
        let mut start = 0;
        for &(slot, t, end) in &block.entries {
            let data = &block.bytes[start..end];
            start = end;
            match slot {
                Slot::Averaged => out.write_encoded(&mut self.averaged, t, t, data)?,
                Slot::Tf => out.write_encoded(&mut self.tf, t, t, data)?,
                Slot::Forward => out.write_encoded(&mut self.forward, t, t, data)?,
                Slot::Backward => out.write_encoded(&mut self.backward, t, t, data)?,
                Slot::Bias => out.write_encoded(&mut self.bias, t, t, data)?,
                Slot::Residuals => out.write_encoded(&mut self.residuals, t, t, data)?,
            }
        }
        Ok(())
    }
}

//! The flight generator: walks the flight sample by sample at 100.16 Hz (and the gyro
//! readout at 1 kHz), in bounded memory, and hands every message to a [`FlightSink`].
//! Pure and seeded: the same config gives the same messages whatever the thread count.
//!
//! Per sample k at t_k:
//! 1. the parent pointing `p(t_k)` in the horizontal frame, converted to the camera-0
//!    attitude `A_k` with the GPS position and the time;
//! 2. the true body rate over [t_k, t_k+1), `ω_k = log(A_kᵀ·A_k+1)/Δt` (conventions §2), or,
//!    with the readout simulated, the same at 1 kHz through the box-car filter;
//! 3. each gyro box's reading `g = k∘(M·Rᵀ·ω) + b + n` (+ magnetic pickup) at its own
//!    read time t_k + δ (`clock_offset_s`, 0 by default): of the rate over
//!    [t_k + δ, t_k+1 + δ), or, with the readout, the box-car's output once the 1 kHz
//!    samples complete by t_k + δ are in (the boxes read in increasing δ; each 1 kHz
//!    sample goes into every box once). Bias, drift and gaps step with t_k;
//! 4. star-camera triggers when the sky speed is low, solutions with noise and latency;
//! 5. coarse sensors, GPS.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::RngExt;
use rand_distr::{Distribution, Normal};

use crate::error::{Error, Result};
use crate::io::metadata::{Record, format_array, format_f64, gyro_box_key, star_camera_key};
use crate::io::topics::GyroBoxId;
use crate::model::astro::{self, HorizontalPointing, Observer};
use crate::model::attitude::Attitude;
use crate::model::gyro::{GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::kinematics::log_so3;
use crate::model::sensor::CoarseReading;
use crate::model::sensor::camera0_from_camera1;
use crate::model::time::{SENSOR_RATE_HZ, SampleClock, Timestamp};
use crate::model::units::{arcsec_to_rad, deg_to_rad};
use crate::sim::coarse::{CoarseSensor, HorizontalTruth};
use crate::sim::config::{GyroBoxConfig, SimConfig, WhiteNoiseLevel};
use crate::sim::gps::GpsTrack;
use crate::sim::motion::ParentMotion;
use crate::sim::noise::{GyroNoise, top_corner_hz};
use crate::sim::readout::{BoxcarReadout, ReadoutClock, mean_lag_s};
use crate::sim::recorded::{RecordedAttitude, ReplayedTriggers};
use crate::sim::rng::{SimRng, Stream, stream_rng};
use crate::sim::star_camera::{
    CameraAlignment, ImageOutcome, Solution, StarCameraModel, TriggerRule, sky_speed_rad_s,
};

/// Where the generator's messages go (the CLI writes them to MCAP; tests may collect).
pub trait FlightSink {
    /// The true camera-0 attitude at a gyro sample.
    fn truth_attitude(&mut self, t: Timestamp, attitude: &Attitude) -> Result<()>;
    /// The parent attitude at one of the times asked for ([`SimInputs::truth_at`]).
    fn truth_attitude_at(&mut self, _t: Timestamp, _attitude: &Attitude) -> Result<()> {
        Ok(())
    }
    /// The true pointing in the horizontal frame.
    fn truth_horizontal(&mut self, t: Timestamp, pointing: &HorizontalPointing) -> Result<()>;
    /// The full true bias of a box.
    fn truth_bias(&mut self, gyro_box: GyroBoxId, t: Timestamp, bias_rad_s: [f64; 3])
    -> Result<()>;
    /// A box's readings over [t, t_next).
    fn gyro(&mut self, gyro_box: GyroBoxId, t: Timestamp, rate_rad_s: [f64; 3]) -> Result<()>;
    /// A box's reading at `t` lost in a telemetry gap (its number is not reused).
    fn gyro_lost(&mut self, _gyro_box: GyroBoxId, _t: Timestamp) -> Result<()> {
        Ok(())
    }
    /// The GPS position.
    fn gps(&mut self, t: Timestamp, observer: &Observer) -> Result<()>;
    /// An image taken (mid-exposure `t`), solved or not.
    fn trigger(
        &mut self,
        t: Timestamp,
        camera: u32,
        exposure_s: f64,
        solved: bool,
        reason: &str,
    ) -> Result<()>;
    /// A solution, published at `publish`.
    fn solution(
        &mut self,
        t: Timestamp,
        publish: Timestamp,
        camera: u32,
        solution: &Solution,
    ) -> Result<()>;
    /// A coarse sensor's reading.
    fn coarse(&mut self, t: Timestamp, sensor: &str, reading: &CoarseReading) -> Result<()>;
}

/// What a finished simulation reports.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SimSummary {
    pub samples: u64,
    pub images: u64,
    pub solutions: u64,
    pub start: String,
    pub end: String,
}

/// The hidden truth and what the team knows, as metadata records.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlightRecords {
    pub truth: Record,
    pub instrument: Record,
}

/// One gyro box's drawn parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct DrawnBox {
    pub id: GyroBoxId,
    pub geometry: GyroGeometry,
    pub gains: [f64; 3],
    pub constant_bias_rad_s: [f64; 3],
    pub alpha: [f64; 3],
    /// What the readout really delays (conventions §2), s; 0 without a readout.
    pub lag_s: f64,
}

fn draw_box(config: &GyroBoxConfig, id: GyroBoxId, seed: u64) -> Result<DrawnBox> {
    let index = match id {
        GyroBoxId::A => 0,
        GyroBoxId::B => 1,
    };
    let mut rng = stream_rng(seed, Stream::GyroBoxParameters(index));
    let normal = |sigma: f64, rng: &mut SimRng| -> f64 {
        match Normal::new(0.0, sigma.max(0.0)) {
            Ok(n) if sigma > 0.0 => n.sample(rng),
            _ => 0.0,
        }
    };
    // Always draw, then override: the other draws do not depend on which are fixed.
    let mut rotation = [0.0; 3];
    let mut misalignment = [0.0; 3];
    for r in &mut rotation {
        *r = normal(deg_to_rad(config.rotation_sigma_deg), &mut rng);
    }
    for m in &mut misalignment {
        *m = normal(deg_to_rad(config.misalignment_sigma_deg), &mut rng);
    }
    if let Some(fixed) = config.rotation_deg {
        rotation = fixed.map(deg_to_rad);
    }
    if let Some(fixed) = config.misalignment_deg {
        misalignment = fixed.map(deg_to_rad);
    }
    let mut gains = [1.0; 3];
    for g in &mut gains {
        *g = 1.0 + normal(config.gain_sigma, &mut rng);
    }
    let mut constant_bias_rad_s = [0.0; 3];
    let max = arcsec_to_rad(config.bias_max_arcsec_s);
    for b in &mut constant_bias_rad_s {
        let u: f64 = rng.random();
        *b = if max > 0.0 {
            (2.0 * u - 1.0) * max
        } else {
            0.0
        };
    }
    let [lo, hi] = config.noise.alpha_range;
    let mut alpha = [lo; 3];
    for a in &mut alpha {
        let u: f64 = rng.random();
        *a = lo + (hi - lo) * u;
    }
    // 0 when the readout is not simulated.
    let lag_s = mean_lag_s(&config.readout);
    Ok(DrawnBox {
        id,
        geometry: GyroGeometry {
            misalignment: MisalignmentAngles::from_array(misalignment),
            rotation: RotationAngles::from_array(rotation),
        },
        gains,
        constant_bias_rad_s,
        alpha,
        lag_s,
    })
}

/// A box being simulated: its parameters and its streaming state.
struct BoxState {
    drawn: DrawnBox,
    config: GyroBoxConfig,
    gyro_from_camera: Matrix3<f64>,
    /// The slow part at the output rate: eq. 2's power law (white off).
    slow: GyroNoise,
    /// The white part: at the output rate, or at 1 kHz before the readout.
    white: Option<Normal<f64>>,
    noise_rng: SimRng,
    readout: Option<BoxcarReadout>,
    /// δ: how far the box's read times t_k + δ trail the master clock's, ns.
    clock_offset_ns: u64,
    /// Without the readout and with δ > 0: the parent at the box's next read time.
    rotation_at_read: Option<Rotation3<f64>>,
}

impl BoxState {
    fn new(config: &GyroBoxConfig, drawn: DrawnBox, seed: u64) -> Result<Self> {
        let index = match drawn.id {
            GyroBoxId::A => 0,
            GyroBoxId::B => 1,
        };
        let readout = if config.readout.enabled {
            Some(BoxcarReadout::new(&config.readout)?)
        } else {
            None
        };
        // With the readout, white noise enters at 1 kHz; the 1/f part and the bias are
        // slow and are added at the output rate (the box-car passes them unchanged apart
        // from its ~38 ms delay, negligible against f_knee = 5 mHz).
        let white_sigma_rad_s = match (&readout, config.white_noise_level) {
            _ if !config.noise.white_enabled => 0.0,
            (None, _) => config.noise.white_sigma_rad_s_at(SENSOR_RATE_HZ),
            (Some(_), WhiteNoiseLevel::Spectrum) => config
                .noise
                .white_sigma_rad_s_at(config.readout.input_rate_hz),
            (Some(r), WhiteNoiseLevel::OutputSample) => {
                config.noise.white_sigma_rad_s_at(SENSOR_RATE_HZ) / r.noise_gain()
            }
        };
        let white = (white_sigma_rad_s > 0.0)
            .then(|| Normal::new(0.0, white_sigma_rad_s).ok())
            .flatten();
        let slow_config = crate::sim::noise::GyroNoiseConfig {
            white_enabled: false,
            ..config.noise.clone()
        };
        let slow = GyroNoise::new(&slow_config, SENSOR_RATE_HZ, drawn.alpha)?;
        Ok(BoxState {
            gyro_from_camera: drawn.geometry.gyro_from_camera(),
            drawn,
            config: config.clone(),
            slow,
            white,
            noise_rng: stream_rng(seed, Stream::GyroBoxNoise(index)),
            readout,
            clock_offset_ns: config.clock_offset_ns(),
            rotation_at_read: None,
        })
    }

    /// The box's read time for the master clock's `t`: t + δ.
    fn read_time(&self, t: Timestamp) -> Timestamp {
        Timestamp::from_nanos(t.as_nanos().saturating_add(self.clock_offset_ns))
    }

    /// The true camera rate over the box's own step [t_k + δ, t_k+1 + δ), from the
    /// master clock's `t`, `t_next` and its rate `omega` over [t_k, t_k+1): `omega`
    /// itself at δ = 0, else `log(A(t_k + δ)ᵀ·A(t_k+1 + δ))/Δt` (conventions §2).
    fn rate_over_own_step(
        &mut self,
        parent: &Parent,
        t: Timestamp,
        t_next: Timestamp,
        omega: &Vector3<f64>,
    ) -> Vector3<f64> {
        if self.clock_offset_ns == 0 {
            return *omega;
        }
        let (t_read, t_read_next) = (self.read_time(t), self.read_time(t_next));
        let rotation = self
            .rotation_at_read
            .take()
            .unwrap_or_else(|| parent.rotation_at(t_read));
        let next = parent.rotation_at(t_read_next);
        self.rotation_at_read = Some(next);
        log_so3(&(rotation.inverse() * next)) / t_read_next.seconds_since(t_read)
    }

    /// The noise-free gyro-axis signal of a camera-frame rate: k∘(M·Rᵀ·ω).
    fn signal(&self, omega_camera_rad_s: &Vector3<f64>) -> [f64; 3] {
        let w = self.gyro_from_camera * omega_camera_rad_s;
        [
            self.drawn.gains[0] * w.x,
            self.drawn.gains[1] * w.y,
            self.drawn.gains[2] * w.z,
        ]
    }

    /// The signal plus white noise.
    fn noisy_signal(&mut self, omega_camera_rad_s: &Vector3<f64>) -> [f64; 3] {
        let mut sample = self.signal(omega_camera_rad_s);
        if let Some(white) = &self.white {
            for s in &mut sample {
                *s += white.sample(&mut self.noise_rng);
            }
        }
        sample
    }
}

/// The bias random-walk density a filter should assume for a box: the random walk
/// whose spectrum meets eq. 2's power law at f_knee, `q = π·f_knee·√(2n)`, rad/s/√s.
pub fn matched_bias_random_walk(config: &GyroBoxConfig) -> f64 {
    if !config.noise.power_law_enabled {
        return 0.0;
    }
    std::f64::consts::PI
        * config.noise.f_knee_hz
        * (2.0 * config.noise.white_psd_rad2_s2_hz()).sqrt()
}

fn draw_alignment(config: &SimConfig) -> CameraAlignment {
    config
        .camera_alignment
        .draw(&mut stream_rng(config.seed, Stream::CameraAlignment))
}

/// Draws every box's parameters and builds the `truth` and `instrument` records.
pub fn draw_records(config: &SimConfig) -> Result<(Vec<DrawnBox>, FlightRecords)> {
    let mut boxes = Vec::new();
    let mut records = FlightRecords::default();
    for (id, box_config) in [
        (GyroBoxId::A, &config.gyro_box_a),
        (GyroBoxId::B, &config.gyro_box_b),
    ] {
        if !box_config.enabled {
            continue;
        }
        let drawn = draw_box(box_config, id, config.seed)?;
        let t = &mut records.truth;
        t.insert(
            gyro_box_key(id, "misalignment_rad"),
            format_array(&drawn.geometry.misalignment.to_array()),
        );
        t.insert(
            gyro_box_key(id, "rotation_rad"),
            format_array(&drawn.geometry.rotation.to_array()),
        );
        t.insert(gyro_box_key(id, "gains"), format_array(&drawn.gains));
        t.insert(gyro_box_key(id, "readout_lag_s"), format_f64(drawn.lag_s));
        // The offset as simulated, to the nanosecond (the lag is from the box's own stamps).
        t.insert(
            gyro_box_key(id, "clock_offset_s"),
            format_f64(box_config.clock_offset_ns() as f64 / 1e9),
        );
        t.insert(
            gyro_box_key(id, "constant_bias_rad_s"),
            format_array(&drawn.constant_bias_rad_s),
        );
        t.insert(gyro_box_key(id, "noise_alpha"), format_array(&drawn.alpha));
        let noise = &box_config.noise;
        if noise.power_law_enabled {
            // What the bank of `sim::noise` is built from (the filter's `simulated_bank`
            // oracle rebuilds it): its PSD exactly as `GyroNoise` computes it.
            let sigma = noise.white_sigma_rad_s_at(SENSOR_RATE_HZ);
            t.insert(
                gyro_box_key(id, "noise_power_law_psd_rad2_s2_hz"),
                format_f64(2.0 * sigma.powi(2) / SENSOR_RATE_HZ),
            );
            t.insert(
                gyro_box_key(id, "noise_f_knee_hz"),
                format_f64(noise.f_knee_hz),
            );
            t.insert(
                gyro_box_key(id, "noise_f_min_hz"),
                format_f64(noise.f_min_hz),
            );
            t.insert(
                gyro_box_key(id, "noise_f_top_hz"),
                format_f64(top_corner_hz(noise.f_knee_hz, SENSOR_RATE_HZ)),
            );
        }
        let i = &mut records.instrument;
        i.insert(gyro_box_key(id, "gains"), format_array(&[1.0, 1.0, 1.0]));
        let step_s = box_config.lag_known_to_ms * 1e-3;
        let known_lag_s = if step_s > 0.0 {
            (drawn.lag_s / step_s).round() * step_s
        } else {
            drawn.lag_s
        };
        i.insert(gyro_box_key(id, "readout_lag_s"), format_f64(known_lag_s));
        // eq. 2's white level as a density d = √(n/2) (what the filter's process noise
        // needs: d²·Δt per step, at any rate); with WhiteNoiseLevel::OutputSample the
        // spectrum is raised by the box-car's noise gain, and so is this.
        let level = match (box_config.readout.enabled, box_config.white_noise_level) {
            (true, WhiteNoiseLevel::OutputSample) => BoxcarReadout::new(&box_config.readout)
                .map(|r| {
                    1.0 / r.noise_gain()
                        * (SENSOR_RATE_HZ / box_config.readout.input_rate_hz).sqrt()
                })
                .unwrap_or(1.0),
            _ => 1.0,
        };
        i.insert(
            gyro_box_key(id, "white_noise_rad_s_per_sqrt_hz"),
            format_f64(if box_config.noise.white_enabled {
                box_config.stated_noise_factor
                    * level
                    * box_config.noise.white_density_rad_s_per_sqrt_hz()
            } else {
                0.0
            }),
        );
        i.insert(
            gyro_box_key(id, "bias_model"),
            if box_config.has_bias() {
                "random_walk".into()
            } else {
                "none".into()
            },
        );
        if box_config.has_bias() {
            i.insert(
                gyro_box_key(id, "bias_random_walk_rad_s_per_sqrt_s"),
                format_f64(box_config.stated_noise_factor * matched_bias_random_walk(box_config)),
            );
        }
        if box_config.noise.power_law_enabled {
            // For `bias_model: power_law` (the record's model stays the random walk): the
            // knee, and the middle of the α range the gyros are drawn from.
            let [lo, hi] = box_config.noise.alpha_range;
            i.insert(
                gyro_box_key(id, "bias_f_knee_hz"),
                format_f64(box_config.noise.f_knee_hz),
            );
            i.insert(gyro_box_key(id, "bias_alpha"), format_f64(0.5 * (lo + hi)));
        }
        boxes.push(drawn);
    }
    let alignment = draw_alignment(config);
    if config.star_cameras > 1 {
        records.truth.insert(
            star_camera_key(1, "alignment_rad"),
            format_array(&alignment.true_rad),
        );
        records.instrument.insert(
            star_camera_key(1, "alignment_rad"),
            format_array(&alignment.measured_rad),
        );
    }
    for camera in 0..config.star_cameras {
        let sc = &config.star_camera;
        records.instrument.insert(
            star_camera_key(camera, "sigma_sky_rad"),
            format_f64(sc.stated_sigma_factor * arcsec_to_rad(sc.sigma_sky_arcsec)),
        );
        records.instrument.insert(
            star_camera_key(camera, "sigma_roll_rad"),
            format_f64(sc.stated_sigma_factor * arcsec_to_rad(sc.sigma_roll_arcsec)),
        );
    }
    for sensor in CoarseSensor::all_enabled(&config.coarse)? {
        let key = format!("coarse.{}.offset_rad", sensor.kind().name());
        records
            .truth
            .insert(key.clone(), format_f64(sensor.true_offset_rad()));
        records
            .instrument
            .insert(key, format_f64(sensor.instrument_offset_rad()));
    }
    Ok((boxes, records))
}

/// The parent motion of the config.
fn parent_motion(config: &SimConfig) -> Result<Box<dyn ParentMotion>> {
    config
        .motion
        .build(&mut stream_rng(config.seed, Stream::Motion))
}

/// Where the observer is: the GPS track, or standing still on the ground.
enum Site {
    Track(GpsTrack),
    Fixed(Observer),
}

impl Site {
    fn observer_at(&self, t_s: f64) -> Observer {
        match self {
            Site::Track(track) => track.observer_at(t_s),
            Site::Fixed(observer) => *observer,
        }
    }
}

/// What a simulation takes from other logs, when anything.
#[derive(Clone, Debug, Default)]
pub struct SimInputs {
    /// The parent pointing recorded elsewhere (`--parent-from`), instead of the motion.
    pub parent: Option<RecordedAttitude>,
    /// Recorded trigger times per camera (`--triggers-from`), instead of the trigger rule.
    pub triggers: Option<Vec<ReplayedTriggers>>,
    /// Times (increasing) to write the exact parent attitude at as well, e.g. a
    /// detector's sample times: what interpolating between gyro samples is measured
    /// against.
    pub truth_at: Vec<Timestamp>,
}

/// The true camera-0 attitude, from the motion and the site or from a recording.
struct Parent {
    motion: Box<dyn ParentMotion>,
    recorded: Option<RecordedAttitude>,
    site: Site,
    start: Timestamp,
}

impl Parent {
    /// `equatorial_from_camera` at `t`.
    fn rotation_at(&self, t: Timestamp) -> Rotation3<f64> {
        match &self.recorded {
            Some(recorded) => recorded.at(t),
            None => {
                let t_s = t.seconds_since(self.start);
                let pointing = self.motion.pointing_at(t_s);
                let observer = self.site.observer_at(t_s);
                astro::equatorial_from_camera_horizontal(&pointing, &observer, t)
            }
        }
    }

    /// The horizontal pointing and the observer at `t`, where `rotation` is
    /// [`rotation_at`](Self::rotation_at)`(t)`, already computed by the caller.
    fn horizontal_at(
        &self,
        t: Timestamp,
        rotation: &Rotation3<f64>,
    ) -> (HorizontalPointing, Observer) {
        let t_s = t.seconds_since(self.start);
        let observer = self.site.observer_at(t_s);
        let pointing = match &self.recorded {
            Some(_) => {
                let attitude = Attitude::from_equatorial_from_camera(rotation);
                astro::horizontal_from_attitude(&attitude, &observer, t)
            }
            None => self.motion.pointing_at(t_s),
        };
        (pointing, observer)
    }
}

/// Runs the whole simulation into `sink`; `progress` is called with the samples done.
pub fn simulate(
    config: &SimConfig,
    inputs: SimInputs,
    sink: &mut dyn FlightSink,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(SimSummary, FlightRecords)> {
    config.validate()?;
    let start = config.start()?;
    let clock = SampleClock::new(start, SENSOR_RATE_HZ);
    let samples = (config.duration_s * SENSOR_RATE_HZ).round() as u64;
    let (drawn, records) = draw_records(config)?;

    let site = match config.motion.fixed_observer() {
        Some(observer) => Site::Fixed(observer),
        None => Site::Track(GpsTrack::new(
            &config.gps,
            &mut stream_rng(config.seed, Stream::Gps),
        )?),
    };
    let parent = Parent {
        motion: parent_motion(config)?,
        recorded: inputs.parent,
        site,
        start,
    };
    let mut replayed = inputs.triggers;
    let truth_at = inputs.truth_at;
    let mut next_truth_at = 0usize;

    let mut boxes = Vec::new();
    for d in drawn {
        let box_config = match d.id {
            GyroBoxId::A => &config.gyro_box_a,
            GyroBoxId::B => &config.gyro_box_b,
        };
        boxes.push(BoxState::new(box_config, d, config.seed)?);
    }
    // All boxes share the readout rate (the config validates each; the clock is one).
    let readout_rate_hz = boxes
        .iter()
        .find(|b| b.readout.is_some())
        .map(|b| b.config.readout.input_rate_hz);

    // Star cameras, each with its own trigger rule and random stream.
    let alignment = draw_alignment(config);
    let camera0_from_camera1 = camera0_from_camera1(alignment.true_rad);
    let mut cameras = Vec::new();
    if config.star_camera.enabled {
        for c in 0..config.star_cameras {
            cameras.push((
                StarCameraModel::new(&config.star_camera, c)?,
                TriggerRule::new(&config.star_camera),
                stream_rng(config.seed, Stream::StarCamera(c as u8)),
            ));
        }
    }
    let mut coarse: Vec<(CoarseSensor, SimRng)> = CoarseSensor::all_enabled(&config.coarse)?
        .into_iter()
        .map(|s| {
            let rng = stream_rng(config.seed, Stream::Coarse(s.kind().index()));
            (s, rng)
        })
        .collect();

    let mut fast = readout_rate_hz.map(|rate_hz| FastInput::new(&parent, start, rate_hz));
    // The boxes read in increasing δ (A first on a tie), so that a box's readout never
    // holds a 1 kHz sample completed after its read time.
    let mut read_order: Vec<usize> = (0..boxes.len()).collect();
    read_order.sort_by_key(|&i| boxes[i].clock_offset_ns);

    let mut rotation = parent.rotation_at(start);
    let mut previous_omega: Option<Vector3<f64>> = None;
    let gps_every = ((SENSOR_RATE_HZ / config.output.gps_rate_hz).round() as u64).max(1);
    let mut summary = SimSummary {
        start: start.to_string(),
        ..SimSummary::default()
    };
    let mut sun_horizontal = (0.0, 0.0);

    for k in 0..samples {
        let t = clock.sample_time(k);
        let t_next = clock.sample_time(k + 1);
        let dt_s = t_next.seconds_since(t);
        let (pointing, observer) = parent.horizontal_at(t, &rotation);
        let next_rotation = parent.rotation_at(t_next);
        // The rate over [t_k, t_k+1): the constant body rate carrying A_k to A_k+1.
        let omega = log_so3(&(rotation.inverse() * next_rotation)) / dt_s;
        let attitude = Attitude::from_equatorial_from_camera(&rotation);
        sink.truth_attitude(t, &attitude)?;
        // The times asked for before the next sample (from the flight's start: any before
        // it go with the first), the parent itself there.
        while let Some(&t_at) = truth_at.get(next_truth_at)
            && t_at < t_next
        {
            let exact = Attitude::from_equatorial_from_camera(&parent.rotation_at(t_at));
            sink.truth_attitude_at(t_at, &exact)?;
            next_truth_at += 1;
        }
        if k.is_multiple_of(config.output.horizontal_every_samples) {
            sink.truth_horizontal(t, &pointing)?;
        }
        if k.is_multiple_of(gps_every) {
            sink.gps(t, &observer)?;
        }

        // Gyros, each at its read time t_k + δ: the 1 kHz samples complete by then into
        // every box's readout, then the box's reading. The bias parts step with t_k.
        let field_camera = magnetic_field_camera(&boxes, &pointing);
        for &i in &read_order {
            let t_read = boxes[i].read_time(t);
            if let Some(fast) = fast.as_mut() {
                fast.feed_until(t_read, &parent, &mut boxes);
            }
            let b = &mut boxes[i];
            let drift = b.slow.next(&mut b.noise_rng);
            let field_gyro = b.gyro_from_camera * field_camera;
            let pickup =
                b.config
                    .noise
                    .magnetic_error_rad_s([field_gyro.x, field_gyro.y, field_gyro.z]);
            let mut bias = [0.0; 3];
            for i in 0..3 {
                bias[i] = b.drawn.constant_bias_rad_s[i] + drift[i] + pickup[i];
            }
            let base = match &b.readout {
                Some(r) => r.output(),
                None => {
                    let own_omega = b.rate_over_own_step(&parent, t, t_next, &omega);
                    b.noisy_signal(&own_omega)
                }
            };
            let reading = [base[0] + bias[0], base[1] + bias[1], base[2] + bias[2]];
            if !reading.iter().all(|v| v.is_finite()) {
                return Err(Error::Numeric {
                    stage: format!("gyro box {} reading", b.drawn.id),
                    time: t_read,
                    reason: "not finite".into(),
                });
            }
            // A telemetry gap loses the reading only: the noise and bias went on. Gaps
            // are in the master clock's flight time.
            if b.config.in_gap(t.seconds_since(start)) {
                sink.gyro_lost(b.drawn.id, t_read)?;
            } else {
                sink.gyro(b.drawn.id, t_read, reading)?;
            }
            if k.is_multiple_of(config.output.truth_bias_every_samples) {
                sink.truth_bias(b.drawn.id, t_read, bias)?;
            }
        }

        // Star cameras: trigger on the camera's own sky speed at mid-exposure t_k.
        if !cameras.is_empty() {
            if k.is_multiple_of(100) {
                sun_horizontal = sun_az_el(&rotation, &pointing, t);
            }
            let sun = astro::sun_direction_j2000(t);
            for (camera, (model, rule, rng)) in cameras.iter_mut().enumerate() {
                let camera = camera as u32;
                let (camera_rotation, camera_omega, camera_prev) = if camera == 0 {
                    (rotation, omega, previous_omega)
                } else {
                    let to1 = camera0_from_camera1.inverse();
                    (
                        rotation * camera0_from_camera1,
                        to1 * omega,
                        previous_omega.map(|w| to1 * w),
                    )
                };
                let speed = sky_speed_rad_s(&camera_omega);
                let accel =
                    camera_prev.map_or(0.0, |w| sky_speed_rad_s(&(camera_omega - w)) / dt_s);
                // Mid-exposure times: recorded ones in [t_k, t_k+1), or the trigger rule's.
                let images: Vec<Timestamp> = match replayed.as_mut() {
                    Some(replays) => match replays.get_mut(camera as usize) {
                        Some(r) => r.due(t, t_next),
                        None => Vec::new(),
                    },
                    None if rule.update(t, speed, accel) => vec![t],
                    None => Vec::new(),
                };
                for t_mid in images {
                    summary.images += 1;
                    // Within the step the rate is held: A(t) = A_k·exp(ω_k·(t − t_k)).
                    let camera_rotation = crate::model::kinematics::propagate_rotation(
                        &camera_rotation,
                        &camera_omega,
                        t_mid.seconds_since(t),
                    );
                    let truth = Attitude::from_equatorial_from_camera(&camera_rotation);
                    let boresight = camera_rotation * Vector3::y();
                    let separation = boresight.angle(&sun);
                    let t = t_mid;
                    match model.image_at_speed(rng, t, &truth, separation, speed) {
                        ImageOutcome::Solved {
                            solution,
                            publish_time,
                        } => {
                            summary.solutions += 1;
                            sink.trigger(t, camera, config.star_camera.exposure_s, true, "solved")?;
                            sink.solution(t, publish_time, camera, &solution)?;
                        }
                        failed @ ImageOutcome::Failed { .. } => {
                            let reason = failed.reason_str();
                            sink.trigger(t, camera, config.star_camera.exposure_s, false, reason)?;
                        }
                    }
                }
            }
        }

        // Coarse sensors.
        let truth_h = HorizontalTruth {
            az_rad: pointing.az_rad,
            el_rad: pointing.el_rad,
            roll_rad: pointing.roll_rad,
            sun_az_rad: sun_horizontal.0,
            sun_el_rad: sun_horizontal.1,
            // The gondola's own pitch is not separated from the telescope's elevation in
            // the parent motion: the encoder and clinometer see the same elevation.
            gondola_pitch_rad: 0.0,
        };
        let t_s = t.seconds_since(start);
        for (sensor, rng) in coarse.iter_mut() {
            if let Some(reading) = sensor.sample(rng, t_s, &truth_h) {
                sink.coarse(t, sensor.kind().name(), &reading)?;
            }
        }

        previous_omega = Some(omega);
        rotation = next_rotation;
        summary.samples += 1;
        if k.is_multiple_of(4096) {
            progress(k, samples);
        }
    }
    for &t_at in &truth_at[next_truth_at.min(truth_at.len())..] {
        let exact = Attitude::from_equatorial_from_camera(&parent.rotation_at(t_at));
        sink.truth_attitude_at(t_at, &exact)?;
    }
    progress(samples, samples);
    summary.end = clock.sample_time(samples.saturating_sub(1)).to_string();
    Ok((summary, records))
}

/// The 1 kHz input clock every box's readout shares, and how far it has fed them.
struct FastInput {
    clock: ReadoutClock,
    /// The next sample to feed, j.
    next_j: u64,
    /// The parent at that sample's start τ_j.
    rotation: Rotation3<f64>,
}

impl FastInput {
    /// The clock at `rate_hz`, started 0.2 s before `start` so the filters are full at t_0.
    fn new(parent: &Parent, start: Timestamp, rate_hz: f64) -> Self {
        let input_start = Timestamp::from_nanos(start.as_nanos().saturating_sub(200_000_000));
        FastInput {
            clock: ReadoutClock::new(input_start, rate_hz),
            next_j: 0,
            rotation: parent.rotation_at(input_start),
        }
    }

    /// Feeds every box, once each, the 1 kHz samples complete by `t_read` and not fed
    /// yet: the true rate over [τ_j, τ_j+1), through each box's geometry with its own
    /// white noise (drawn for a box without a readout too, which discards it).
    fn feed_until(&mut self, t_read: Timestamp, parent: &Parent, boxes: &mut [BoxState]) {
        for j in self.clock.due(t_read) {
            let (tau, tau_next) = (self.clock.input_time(j), self.clock.input_time(j + 1));
            debug_assert_eq!(j, self.next_j);
            let next = parent.rotation_at(tau_next);
            let omega = log_so3(&(self.rotation.inverse() * next)) / tau_next.seconds_since(tau);
            for b in boxes.iter_mut() {
                let sample = b.noisy_signal(&omega);
                if let Some(r) = b.readout.as_mut() {
                    r.push(sample);
                }
            }
            self.rotation = next;
            self.next_j = j + 1;
        }
    }
}

/// The geomagnetic field in camera-0 axes (gauss), from the horizontal pointing: the
/// field is fixed in the local frame, the gondola turns in it.
fn magnetic_field_camera(boxes: &[BoxState], pointing: &HorizontalPointing) -> Vector3<f64> {
    let Some(b) = boxes.first() else {
        return Vector3::zeros();
    };
    let c = &b.config;
    let declination = deg_to_rad(c.magnetic_declination_deg);
    // ENU: x east, y north, z up.
    let field_enu = Vector3::new(
        c.magnetic_field_horizontal_gauss * declination.sin(),
        c.magnetic_field_horizontal_gauss * declination.cos(),
        c.magnetic_field_vertical_gauss,
    );
    astro::horizontal_from_camera(pointing).inverse() * field_enu
}

/// The sun's azimuth and elevation in the observer's horizontal frame.
fn sun_az_el(
    equatorial_from_camera: &Rotation3<f64>,
    pointing: &HorizontalPointing,
    t: Timestamp,
) -> (f64, f64) {
    let horizontal_from_equatorial =
        astro::horizontal_from_camera(pointing) * equatorial_from_camera.inverse();
    let sun = horizontal_from_equatorial * astro::sun_direction_j2000(t);
    let az = sun.x.atan2(sun.y).rem_euclid(std::f64::consts::TAU);
    let el = sun.z.clamp(-1.0, 1.0).asin();
    (az, el)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::exp_so3;
    use crate::sim::config::GyroGapConfig;
    use std::f64::consts::TAU;

    /// Keeps the gyro readings, the true biases and the truth attitudes, drops the rest.
    #[derive(Default)]
    struct Readings {
        gyro: Vec<(GyroBoxId, Timestamp, [f64; 3])>,
        lost: Vec<(GyroBoxId, Timestamp)>,
        bias: Vec<(GyroBoxId, Timestamp, [f64; 3])>,
        truth: usize,
        truth_at: Vec<(Timestamp, Attitude)>,
    }

    impl Readings {
        /// One box's readings, (stamp, rates), in order.
        fn of(&self, id: GyroBoxId) -> Vec<(Timestamp, [f64; 3])> {
            let readings = self.gyro.iter().filter(|(box_id, _, _)| *box_id == id);
            readings.map(|&(_, t, rate)| (t, rate)).collect()
        }

        /// One box's true-bias stamps.
        fn bias_times(&self, id: GyroBoxId) -> Vec<Timestamp> {
            let biases = self.bias.iter().filter(|(box_id, _, _)| *box_id == id);
            biases.map(|&(_, t, _)| t).collect()
        }
    }

    impl FlightSink for Readings {
        fn truth_attitude(&mut self, _: Timestamp, _: &Attitude) -> Result<()> {
            self.truth += 1;
            Ok(())
        }
        fn truth_attitude_at(&mut self, t: Timestamp, a: &Attitude) -> Result<()> {
            self.truth_at.push((t, *a));
            Ok(())
        }
        fn truth_horizontal(&mut self, _: Timestamp, _: &HorizontalPointing) -> Result<()> {
            Ok(())
        }
        fn truth_bias(&mut self, id: GyroBoxId, t: Timestamp, bias_rad_s: [f64; 3]) -> Result<()> {
            self.bias.push((id, t, bias_rad_s));
            Ok(())
        }
        fn gyro(&mut self, id: GyroBoxId, t: Timestamp, rate_rad_s: [f64; 3]) -> Result<()> {
            self.gyro.push((id, t, rate_rad_s));
            Ok(())
        }
        fn gyro_lost(&mut self, id: GyroBoxId, t: Timestamp) -> Result<()> {
            self.lost.push((id, t));
            Ok(())
        }
        fn gps(&mut self, _: Timestamp, _: &Observer) -> Result<()> {
            Ok(())
        }
        fn trigger(&mut self, _: Timestamp, _: u32, _: f64, _: bool, _: &str) -> Result<()> {
            Ok(())
        }
        fn solution(&mut self, _: Timestamp, _: Timestamp, _: u32, _: &Solution) -> Result<()> {
            Ok(())
        }
        fn coarse(&mut self, _: Timestamp, _: &str, _: &CoarseReading) -> Result<()> {
            Ok(())
        }
    }

    fn run(config: &SimConfig) -> Readings {
        run_with(config, SimInputs::default())
    }

    fn run_with(config: &SimConfig, inputs: SimInputs) -> Readings {
        let mut sink = Readings::default();
        simulate(config, inputs, &mut sink, &mut |_, _| {}).expect("simulate");
        sink
    }

    /// A parent nodding about a fixed axis, θ = 1°·sin(2π·0.5 Hz·(t − t₀)), recorded
    /// every 5 ms from t₀ = `start` − 1 s to 1 s past `duration_s`: fixed in absolute
    /// time, whatever a flight's start, and its rate (up to 3.1°/s) moves by up to
    /// 0.04°/s = 7e-4 rad/s in 4 ms.
    fn nodding_parent(start: Timestamp, duration_s: f64) -> RecordedAttitude {
        let equatorial_from_base = Attitude::new(1.0, -0.6, 0.2).equatorial_from_camera();
        let axis = Vector3::new(0.3, -0.5, 1.0).normalize();
        let first = start.offset_by_s(-1.0).expect("after the epoch");
        let count = ((duration_s + 2.0) * 200.0) as u64 + 1;
        let samples: Vec<(Timestamp, Attitude)> = (0..count)
            .map(|i| {
                let t = Timestamp::from_nanos(first.as_nanos() + i * 5_000_000);
                let angle_rad = deg_to_rad(1.0) * (TAU * 0.5 * t.seconds_since(first)).sin();
                let rotation = equatorial_from_base * exp_so3(&(axis * angle_rad));
                (t, Attitude::from_equatorial_from_camera(&rotation))
            })
            .collect();
        RecordedAttitude::new(&samples, 0.0).expect("recorded parent")
    }

    /// Two identical noise-free boxes (the white-noise preset without its noise:
    /// identity geometry, unit gains, no bias), B read `offset_s` after the master
    /// clock; 5 s, no cameras.
    fn noise_free_config(readout: bool, offset_s: f64) -> SimConfig {
        let mut config = SimConfig::preset("white-noise").expect("preset");
        config.duration_s = 5.0;
        config.star_cameras = 0;
        for b in [&mut config.gyro_box_a, &mut config.gyro_box_b] {
            b.noise.white_enabled = false;
            b.rotation_deg = Some([0.0; 3]);
            b.misalignment_deg = Some([0.0; 3]);
            b.readout.enabled = readout;
        }
        config.gyro_box_b.clock_offset_s = offset_s;
        config
    }

    #[test]
    fn an_offset_box_reads_what_a_master_clock_started_that_much_later_reads() {
        const OFFSET_NS: u64 = 4_000_000;
        for readout in [false, true] {
            let config = noise_free_config(readout, 4e-3);
            let start = config.start().expect("start");
            let parent = nodding_parent(start, config.duration_s);
            let inputs = || SimInputs {
                parent: Some(parent.clone()),
                triggers: None,
                ..SimInputs::default()
            };
            let flight = run_with(&config, inputs());
            // Box A of a flight whose master clock starts 4 ms later.
            let mut later = noise_free_config(readout, 0.0);
            later.start_utc = Timestamp::from_nanos(start.as_nanos() + OFFSET_NS).to_string();
            let later_a = run_with(&later, inputs()).of(GyroBoxId::A);
            let (a, b) = (flight.of(GyroBoxId::A), flight.of(GyroBoxId::B));
            assert!(a.len() == b.len() && b.len() == later_a.len() && !b.is_empty());
            let (mut err_rad_s, mut moved_rad_s) = (0.0_f64, 0.0_f64);
            for (((t_a, rate_a), (t_b, rate_b)), (t_later, rate_later)) in
                a.iter().zip(&b).zip(&later_a)
            {
                assert_eq!(t_b.as_nanos(), t_a.as_nanos() + OFFSET_NS, "B's stamp");
                assert_eq!(t_later, t_b, "the later clock's stamp");
                for i in 0..3 {
                    err_rad_s = err_rad_s.max((rate_b[i] - rate_later[i]).abs());
                    moved_rad_s = moved_rad_s.max((rate_b[i] - rate_a[i]).abs());
                }
            }
            // Equal but for the rounding of the readout's running sums, whose history
            // differs (B's readout took 4 more 1 kHz samples before the flight)...
            assert!(
                err_rad_s < 1e-13,
                "readout {readout}: B and the later clock's A differ by {err_rad_s:e} rad/s"
            );
            // ...while the data moved with the stamps: 4 ms of the nod is 7e-4 rad/s.
            assert!(
                moved_rad_s > 3e-4,
                "readout {readout}: B differs from A by only {moved_rad_s:e} rad/s"
            );
            let bias_a = flight.bias_times(GyroBoxId::A);
            let bias_b = flight.bias_times(GyroBoxId::B);
            assert!(bias_a.len() == bias_b.len());
            for (t_a, t_b) in bias_a.iter().zip(&bias_b) {
                assert_eq!(t_b.as_nanos(), t_a.as_nanos() + OFFSET_NS, "B's true bias");
            }
        }
        let (_, records) = draw_records(&noise_free_config(true, 4e-3)).expect("records");
        let recorded = |id| {
            records.truth[&gyro_box_key(id, "clock_offset_s")]
                .parse::<f64>()
                .expect("a number")
        };
        assert!(recorded(GyroBoxId::A) == 0.0 && (recorded(GyroBoxId::B) - 4e-3).abs() < 1e-15);
    }

    #[test]
    fn an_offset_on_box_b_changes_nothing_of_box_a() {
        let mut config = SimConfig::preset("full-noise").expect("preset");
        config.duration_s = 10.0;
        config.gyro_box_b.gaps = vec![GyroGapConfig {
            start_s: 3.0,
            duration_s: 2.0,
        }];
        let together = run(&config);
        config.gyro_box_b.clock_offset_s = 4e-3;
        let apart = run(&config);
        let later = |t: Timestamp| Timestamp::from_nanos(t.as_nanos() + 4_000_000);
        // A and the truth bit-identical: A never sees the 1 kHz samples B reads after it.
        assert!(
            apart.of(GyroBoxId::A) == together.of(GyroBoxId::A),
            "A's readings"
        );
        assert_eq!(apart.truth, together.truth);
        let biases_of_a = |r: &Readings| -> Vec<_> {
            let biases = r.bias.iter().filter(|(id, _, _)| *id == GyroBoxId::A);
            biases.copied().collect()
        };
        assert!(
            biases_of_a(&apart) == biases_of_a(&together),
            "A's true bias"
        );
        // B: the readings of the same master steps lost to the gap, every stamp 4 ms on,
        // and other readings (other 1 kHz samples through the readout).
        let lost = |r: &Readings| -> Vec<Timestamp> { r.lost.iter().map(|&(_, t)| t).collect() };
        let lost_together = lost(&together);
        assert!(
            (199..=201).contains(&lost_together.len()),
            "{lost_together:?}"
        );
        assert!(lost(&apart) == lost_together.into_iter().map(later).collect::<Vec<_>>());
        let (b_together, b_apart) = (together.of(GyroBoxId::B), apart.of(GyroBoxId::B));
        assert_eq!(b_apart.len(), b_together.len());
        for ((t_apart, rate_apart), (t_together, rate_together)) in b_apart.iter().zip(&b_together)
        {
            assert_eq!(*t_apart, later(*t_together), "B's stamp");
            assert!(
                rate_apart != rate_together,
                "B's reading at {t_apart} did not move"
            );
        }
    }

    #[test]
    fn a_gyro_gap_loses_exactly_its_readings_and_changes_no_other() {
        let mut config = SimConfig::preset("full-noise").expect("preset");
        config.duration_s = 20.0;
        config.star_cameras = 0;
        let without = run(&config);
        config.gyro_box_a.gaps = vec![GyroGapConfig {
            start_s: 5.0,
            duration_s: 2.5,
        }];
        let with = run(&config);
        let start = config.start().expect("start");
        assert_eq!(with.truth, without.truth, "the truth is not gapped");
        let in_gap = |id: GyroBoxId, t: Timestamp| {
            id == GyroBoxId::A && (5.0..7.5).contains(&t.seconds_since(start))
        };
        let kept: Vec<_> = without
            .gyro
            .iter()
            .filter(|(id, t, _)| !in_gap(*id, *t))
            .copied()
            .collect();
        // 2.5 s at 100.16 Hz (250.4 samples) from box A only; box B and every other
        // reading bit-identical.
        let lost = without.gyro.len() - kept.len();
        assert!((250..=251).contains(&lost), "{lost} readings lost");
        assert!(kept == with.gyro, "readings outside the gap changed");
    }

    #[test]
    fn the_parent_at_asked_times_is_exact_and_changes_no_reading() {
        let config = noise_free_config(false, 0.0);
        let start = config.start().expect("start");
        let plain = run(&config);
        // Times between samples, one on a sample, one before the start, one past the end.
        let mut asked: Vec<Timestamp> = (0..50)
            .map(|k| Timestamp::from_nanos(start.as_nanos() + 3_700_000 + k * 23_456_789))
            .collect();
        asked.insert(0, Timestamp::from_nanos(start.as_nanos() - 1_000_000));
        asked.insert(1, start);
        let end = start.offset_by_s(config.duration_s + 0.5).expect("end");
        asked.push(end);
        let inputs = SimInputs {
            truth_at: asked.clone(),
            ..SimInputs::default()
        };
        let with = run_with(&config, inputs);
        assert_eq!(with.gyro, plain.gyro, "asking for truth draws nothing");
        assert_eq!(with.truth, plain.truth);
        let times: Vec<Timestamp> = with.truth_at.iter().map(|(t, _)| *t).collect();
        assert_eq!(times, asked, "every time asked, in order");
        // Each is the parent itself at that time.
        let parent = Parent {
            motion: parent_motion(&config).expect("motion"),
            recorded: None,
            site: match config.motion.fixed_observer() {
                Some(observer) => Site::Fixed(observer),
                None => Site::Track(
                    GpsTrack::new(&config.gps, &mut stream_rng(config.seed, Stream::Gps))
                        .expect("gps"),
                ),
            },
            start,
        };
        for (t, a) in &with.truth_at {
            let exact = Attitude::from_equatorial_from_camera(&parent.rotation_at(*t));
            assert_eq!(*a, exact);
        }
    }
}

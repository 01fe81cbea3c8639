//! The real-time attitude estimator, as on board (paper §2): a time stream of each
//! sensor's attitude, carried on with the gyros between its readings and averaged with
//! each new one; the gondola's attitude at every sample the weighted average of the
//! sensors that work; each sensor's offset to the star cameras re-measured whenever a
//! star-camera solution arrives.
//!
//! It works in the horizontal frame, where the coarse sensors read: azimuth sensors
//! (magnetometer, sun sensor, dGPS) constrain az, elevation sensors (clinometer,
//! encoder, dGPS pitch) el. The gyros give the az/el rates through the current estimate
//! (eq. 1 read in the horizontal frame, `ra = 90° − az`, `dec = el`, with the Earth's
//! rotation taken out), and the readout lag is removed by carrying the last rate on over
//! it. The horizontal roll, which no coarse sensor sees, is held (a gondola does not roll
//! about its boresight beyond its pendulation): the configured value, then each
//! star-camera solution's. Star-camera solutions are used from their publish time on
//! only, carried from their mid-exposure to then by the gyros; so the estimate is causal
//! and [`RealtimeEstimator::step`] takes one sample at a time.
//!
//! Each stream's σ grows with the gyros' error model: the geometry's error (R is not
//! known in flight) in proportion to the angle turned through, the bias's in proportion
//! to time (both linearly, as systematic errors do), and the random walk in quadrature.
//! With star cameras, each pair of solutions also re-scales the gyros' az/el increments
//! ([`crate::realtime::gyro_fit`]), after which the gyros carry a solution across a
//! 40 s throw to a few hundredths of a degree and the error model shrinks to match.

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::model::astro::Observer;
use crate::model::gyro::GyroInverse;
use crate::model::sensor::{CoarseReading, CoarseSensorKind};
use crate::model::sensor::{StarCameraSolution, camera0_from_camera1};
use crate::model::time::Timestamp;
use crate::model::units::wrap_pi;
use crate::realtime::channel::{Angle, Channel, OffsetFilter, UpdateOutcome};
use crate::realtime::config::Settings;
use crate::realtime::frame::{
    EquatorialFrame, GpsStatus, GpsTracker, SIDEREAL_RATE_RAD_S, horizontal_of,
};
use crate::realtime::gyro_fit::GyroFit;
use crate::realtime::odometer::{Odometer, OdometerReading};
pub use crate::realtime::sensor::{
    ChannelView, Counters, Estimate, Horizontal, SensorId, SensorSet,
};

/// Below this cos(el) the azimuth rate is taken at this value (the zenith).
const MIN_COS_EL: f64 = 1e-3;
/// A floor on the difference of two star-camera solutions beyond their σ's, rad (20″).
const PAIR_FLOOR_RAD: f64 = 9.696_273_622e-5;

/// A sensor's two channels (az, el), each present when the sensor is enabled.
type SensorChannels = [Option<Channel>; 2];

fn slot(angle: Angle) -> usize {
    match angle {
        Angle::Azimuth => 0,
        Angle::Elevation => 1,
    }
}

/// The gondola's own estimate of one angle: the last average, carried on by the gyros
/// when no sensor works.
#[derive(Copy, Clone, Debug)]
struct Gondola {
    value_rad: f64,
    sigma_rad: f64,
    started: bool,
}

/// The previous sample: its time and its az/el rates.
#[derive(Copy, Clone, Debug)]
struct Previous {
    t: Timestamp,
    rate_rad_s: [f64; 2],
}

/// The estimator. Feed it inputs with the `push_*` methods as they arrive (in time
/// order), and call [`step`](Self::step) at every gyro sample.
#[derive(Clone, Debug)]
pub struct RealtimeEstimator {
    settings: Settings,
    gyro: GyroInverse,
    gyro_bias_rad_s: Vector3<f64>,
    channels: [SensorChannels; 6],
    used: [[bool; 2]; 6],
    gondola: [Gondola; 2],
    roll_rad: f64,
    previous: Option<Previous>,
    /// The in-flight fit of the gyros' increments, from the first elevation on.
    gyro_fit: Option<GyroFit>,
    /// The last star-camera solution used, for the next pair: its mid-exposure, az, el
    /// and the odometers then.
    last_fix: Option<(Timestamp, [f64; 2], OdometerReading)>,
    odometer: Odometer,
    gps: GpsTracker,
    frame: EquatorialFrame,
    pending_gps: Vec<(Timestamp, Observer)>,
    pending_coarse: Vec<(Timestamp, CoarseSensorKind, CoarseReading)>,
    pending_star: Vec<StarCameraSolution>,
    history_ns: u64,
    estimate: Estimate,
    counters: Counters,
}

impl RealtimeEstimator {
    /// An estimator with nothing read yet.
    pub fn new(settings: Settings) -> Result<Self> {
        let gyro = settings.gyro_box.inverse().ok_or_else(|| Error::Config {
            field: "gyro".into(),
            reason: "the gyro geometry or gains are singular".into(),
        })?;
        let mut channels: [SensorChannels; 6] = Default::default();
        for id in SensorId::ALL {
            channels[id.index()] = match id.coarse() {
                Some(kind) => match settings.sensor(kind) {
                    Some(s) if s.enabled => [Angle::Azimuth, Angle::Elevation].map(|angle| {
                        // The primary angle's offset is the pre-flight one; a second angle
                        // (dGPS pitch) starts at 0 with the same σ.
                        let offset_rad = if angle == id.primary() {
                            s.offset_rad
                        } else {
                            0.0
                        };
                        let offset = OffsetFilter::preflight(
                            offset_rad,
                            s.offset_sigma_rad,
                            s.offset_drift_rad2_s,
                        );
                        Some(Channel::new(
                            angle,
                            s.sigma_rad,
                            s.gate_sigma,
                            s.stale_after_s,
                            offset,
                        ))
                    }),
                    _ => [None, None],
                },
                None if settings.use_star_cameras => {
                    [Angle::Azimuth, Angle::Elevation].map(|angle| {
                        Some(Channel::new(
                            angle,
                            settings.star_sigma_floor_rad,
                            f64::INFINITY,
                            settings.star_stale_after_s,
                            OffsetFilter::none(),
                        ))
                    })
                }
                None => [None, None],
            };
        }
        let history_s = settings.max_latency_s + settings.offset_window_s + 1.0;
        let gondola = Gondola {
            value_rad: 0.0,
            sigma_rad: f64::INFINITY,
            started: false,
        };
        Ok(RealtimeEstimator {
            gyro,
            gyro_bias_rad_s: Vector3::from(settings.gyro_bias_rad_s),
            channels,
            used: [[false; 2]; 6],
            gondola: [gondola; 2],
            roll_rad: settings.horizontal_roll_rad,
            previous: None,
            gyro_fit: None,
            last_fix: None,
            odometer: Odometer::new(history_s),
            gps: GpsTracker::new(
                settings.initial_observer,
                settings.initial_position_sigma_rad,
                settings.gps_stale_after_s,
                settings.gps_velocity_sigma_m_s,
            ),
            frame: EquatorialFrame::new(settings.frame_refresh_s),
            pending_gps: Vec::new(),
            pending_coarse: Vec::new(),
            pending_star: Vec::new(),
            history_ns: (history_s * 1e9) as u64,
            estimate: Estimate {
                t: Timestamp::default(),
                horizontal: None,
                equatorial: None,
                gps: GpsStatus::None,
                gps_age_s: 0.0,
                used: SensorSet::default(),
            },
            counters: Counters::default(),
            settings,
        })
    }

    /// The settings it runs on.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// A GPS fix, used from the first step at or after `t`.
    pub fn push_gps(&mut self, t: Timestamp, observer: Observer) {
        self.pending_gps.push((t, observer));
    }

    /// A coarse reading, used at the first step at or after `t`.
    pub fn push_coarse(&mut self, t: Timestamp, kind: CoarseSensorKind, reading: CoarseReading) {
        self.pending_coarse.push((t, kind, reading));
    }

    /// A star-camera solution, used at the first step at or after its publish time.
    pub fn push_star_camera(&mut self, fix: StarCameraSolution) {
        self.pending_star.push(fix);
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    /// The GPS fixes and dropouts seen.
    pub fn gps(&self) -> &GpsTracker {
        &self.gps
    }

    /// The in-flight gyro fit, once the elevation is known.
    pub fn gyro_fit(&self) -> Option<&GyroFit> {
        self.gyro_fit.as_ref()
    }

    /// Counts so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// One angle of a sensor's stream, if the sensor is enabled and has started it.
    pub fn channel(&self, id: SensorId, angle: Angle) -> Option<ChannelView> {
        let c = self.channels[id.index()][slot(angle)].as_ref()?;
        if !c.started {
            return None;
        }
        let t = self.estimate.t;
        Some(ChannelView {
            value_rad: c.value_rad,
            sigma_rad: c.sigma_rad,
            offset_rad: c.offset.value_rad,
            offset_sigma_rad: c.offset.variance_rad2.sqrt(),
            working: c.working(t),
            used: self.used[id.index()][slot(angle)],
            age_s: c.last_reading.map_or(f64::INFINITY, |l| t.seconds_since(l)),
        })
    }

    /// Whether the estimator has a stream for `id` at all (the sensor is enabled).
    pub fn has_sensor(&self, id: SensorId) -> bool {
        self.channels[id.index()].iter().any(Option::is_some)
    }

    /// The sensor's offset filter of `angle` (for the summary).
    pub fn offset(&self, id: SensorId, angle: Angle) -> Option<&OffsetFilter> {
        self.channels[id.index()][slot(angle)]
            .as_ref()
            .map(|c| &c.offset)
    }

    /// Processes the gyro sample at `t` (its reading `rate_rad_s`, the rates over
    /// [t, t_next) as read out) with every input pushed for times up to `t`, and returns
    /// the estimate at `t`. Samples must come in increasing time.
    pub fn step(&mut self, t: Timestamp, gyro_rate_rad_s: [f64; 3]) -> &Estimate {
        self.counters.samples += 1;
        self.take_gps(t);
        let position = self.gps.position_at(t);
        if let Some(p) = &position {
            self.frame.refresh(t, &p.observer, false);
        }
        let rates = self.horizontal_rates(gyro_rate_rad_s, position.map(|p| p.observer.lat_rad));
        self.propagate(t, rates);
        self.previous = Some(Previous {
            t,
            rate_rad_s: rates,
        });
        self.take_coarse(t, rates);
        self.take_star_cameras(t);
        self.combine(t);
        let horizontal = self.horizontal();
        let equatorial = match (&horizontal, &position) {
            (Some(h), Some(p)) => self.frame.equatorial(
                t,
                h.az_rad,
                h.el_rad,
                h.sigma_az_rad,
                h.sigma_el_rad,
                p.sigma_rad,
            ),
            _ => None,
        };
        let mut used = SensorSet::default();
        for id in SensorId::ALL {
            if self.used[id.index()].iter().any(|u| *u) {
                used.insert(id);
            }
        }
        self.estimate = Estimate {
            t,
            horizontal,
            equatorial,
            gps: position.map_or(GpsStatus::None, |p| p.status),
            gps_age_s: position.map_or(0.0, |p| p.age_s),
            used,
        };
        &self.estimate
    }

    /// Az and el rates from a gyro reading, through the current estimate (eq. 1 in the
    /// horizontal frame: `az' = (sψ·ω1 − cψ·ω3)/cos el`, `el' = cψ·ω1 + sψ·ω3`, with ω the
    /// camera rate relative to the horizontal frame, `ω_C − H_Cᵀ·Ω⊕`, and ψ the
    /// horizontal roll).
    #[inline]
    fn horizontal_rates(&self, gyro_rate_rad_s: [f64; 3], lat_rad: Option<f64>) -> [f64; 2] {
        let omega = self
            .gyro
            .camera_rates(&Vector3::from(gyro_rate_rad_s), &self.gyro_bias_rad_s);
        let az_rad = self.gondola[0].value_rad;
        let el_rad = if self.gondola[1].started {
            self.gondola[1].value_rad
        } else {
            0.0
        };
        let (s_roll, c_roll) = self.roll_rad.sin_cos();
        let (s_el, c_el) = el_rad.sin_cos();
        let earth = match lat_rad {
            Some(lat_rad) => {
                // Ω⊕ in ENU is Ω·(0, cos φ, sin φ); into camera axes by H_Cᵀ =
                // Ry(−roll)·Rx(−el)·Rz(az).
                let (s_lat, c_lat) = lat_rad.sin_cos();
                let (s_az, c_az) = az_rad.sin_cos();
                let (y, z) = (SIDEREAL_RATE_RAD_S * c_lat, SIDEREAL_RATE_RAD_S * s_lat);
                let v1 = Vector3::new(-s_az * y, c_az * y, z);
                let v2 = Vector3::new(v1.x, c_el * v1.y + s_el * v1.z, -s_el * v1.y + c_el * v1.z);
                Vector3::new(
                    c_roll * v2.x - s_roll * v2.z,
                    v2.y,
                    s_roll * v2.x + c_roll * v2.z,
                )
            }
            None => Vector3::zeros(),
        };
        let w = omega - earth;
        let c_el = c_el.max(MIN_COS_EL);
        [
            (s_roll * w.x - c_roll * w.z) / c_el,
            c_roll * w.x + s_roll * w.z,
        ]
    }

    /// Carries every stream from the previous sample to `t`. The reading at t_k holds
    /// the rates over [t_k − lag, t_k+1 − lag): the attitude at t_k is the one at
    /// t_k − lag carried on over the lag at the latest rate, so the increment is
    /// `rate_prev·dt + (rate_now − rate_prev)·lag`.
    #[inline]
    fn propagate(&mut self, t: Timestamp, rates: [f64; 2]) {
        let Some(previous) = self.previous else {
            self.odometer.push(t, [0.0; 2], [0.0; 2]);
            return;
        };
        let dt_s = t.seconds_since(previous.t).max(0.0);
        let lag_s = self.settings.readout_lag_s;
        let raw = [0, 1]
            .map(|i| previous.rate_rad_s[i] * dt_s + (rates[i] - previous.rate_rad_s[i]) * lag_s);
        let c_el = if self.gondola[1].started {
            self.gondola[1].value_rad.cos().max(MIN_COS_EL)
        } else {
            1.0
        };
        if self.gyro_fit.is_none() && self.gondola[1].started {
            let s = &self.settings;
            self.gyro_fit = Some(GyroFit::new(
                s.gain_error,
                s.cross_coupling,
                s.bias_sigma_rad_s,
                s.bias_walk_rad_s_sqrt_s,
                c_el,
                s.learn_gyros_in_flight && s.use_star_cameras,
            ));
        }
        let delta = match &self.gyro_fit {
            Some(fit) => fit.correct(raw, dt_s),
            None => raw,
        };
        let growth = self.gyro_error(raw, [raw[0].abs(), raw[1].abs()], dt_s, c_el);
        let s = &self.settings;
        let walk_el = s.arw_rad_sqrt_s * s.arw_rad_sqrt_s * dt_s;
        let walk = [walk_el / (c_el * c_el), walk_el];
        for sensor in self.channels.iter_mut() {
            for (i, channel) in sensor.iter_mut().enumerate() {
                if let Some(c) = channel {
                    c.propagate(delta[i], growth[i], walk[i]);
                }
            }
        }
        for (i, g) in self.gondola.iter_mut().enumerate() {
            if g.started {
                g.value_rad += delta[i];
                let grown = g.sigma_rad + growth[i];
                g.sigma_rad = (grown * grown + walk[i]).sqrt();
            }
        }
        self.odometer.push(t, delta, raw);
    }

    /// The gyros' error `[az, el]` over raw increments `raw` (signed), travels `travel`
    /// (Σ|Δ|) and `dt_s`: the in-flight fit's once there is one, else the pre-flight
    /// error model (the geometry's error in proportion to the travel, the bias's to the
    /// time; linear, as systematic errors add).
    #[inline]
    fn gyro_error(&self, raw: [f64; 2], travel: [f64; 2], dt_s: f64, c_el: f64) -> [f64; 2] {
        if let Some(fit) = &self.gyro_fit {
            return fit.error(raw, travel, dt_s);
        }
        let s = &self.settings;
        let bias_rad = s.bias_sigma_rad_s * dt_s.abs();
        [
            s.gain_error * travel[0] + (s.cross_coupling * travel[1] + bias_rad) / c_el,
            s.gain_error * travel[1] + s.cross_coupling * travel[0] * c_el + bias_rad,
        ]
    }

    fn take_gps(&mut self, t: Timestamp) {
        if self.pending_gps.is_empty() {
            return;
        }
        let mut pending = std::mem::take(&mut self.pending_gps);
        pending.retain(|(tg, observer)| {
            if *tg <= t {
                self.gps.push(*tg, *observer);
                false
            } else {
                true
            }
        });
        self.pending_gps = pending;
    }

    fn take_coarse(&mut self, t: Timestamp, rates: [f64; 2]) {
        if self.pending_coarse.is_empty() {
            return;
        }
        let mut pending = std::mem::take(&mut self.pending_coarse);
        pending.retain(|(tr, kind, reading)| {
            if *tr <= t {
                self.coarse_reading(t, *tr, *kind, reading, rates);
                false
            } else {
                true
            }
        });
        self.pending_coarse = pending;
    }

    /// One coarse reading taken at `t_reading` ≤ `t`, compared with its stream at `t`
    /// (carried over the difference at the current rate).
    fn coarse_reading(
        &mut self,
        t: Timestamp,
        t_reading: Timestamp,
        kind: CoarseSensorKind,
        reading: &CoarseReading,
        rates: [f64; 2],
    ) {
        self.counters.coarse_readings += 1;
        if !reading.valid {
            self.counters.coarse_invalid += 1;
            return;
        }
        let keep_since = Timestamp::from_nanos(t.as_nanos().saturating_sub(self.history_ns));
        let late_s = t.seconds_since(t_reading);
        let sensor = &mut self.channels[SensorId::of(kind).index()];
        for (i, value) in [reading.az_rad, reading.el_rad].into_iter().enumerate() {
            let (Some(value_rad), Some(channel)) = (value, sensor[i].as_mut()) else {
                continue;
            };
            if !value_rad.is_finite() {
                continue;
            }
            let restart = !channel.working(t);
            let outcome = channel.update(t, value_rad + rates[i] * late_s, restart);
            if outcome == UpdateOutcome::Rejected {
                self.counters.coarse_rejected += 1;
            }
            channel.remember(t_reading, value_rad, keep_since);
        }
    }

    fn take_star_cameras(&mut self, t: Timestamp) {
        if self.pending_star.is_empty() {
            return;
        }
        let mut pending = std::mem::take(&mut self.pending_star);
        pending.retain(|fix| {
            if fix.publish_time <= t {
                self.star_camera(t, fix);
                false
            } else {
                true
            }
        });
        self.pending_star = pending;
    }

    /// A star-camera solution arriving at `t`: carried from its mid-exposure to `t` by
    /// the gyros, it updates the star-camera stream (which then dominates the average),
    /// sets the horizontal roll, and re-measures every coarse sensor's offset from the
    /// readings around its mid-exposure.
    fn star_camera(&mut self, t: Timestamp, fix: &StarCameraSolution) {
        if !self.settings.use_star_cameras {
            self.counters.star_solutions_ignored += 1;
            return;
        }
        let (Some(then), age_s) = (self.odometer.at(fix.t), t.seconds_since(fix.t)) else {
            self.counters.star_solutions_late += 1;
            return;
        };
        if age_s > self.settings.max_latency_s {
            self.counters.star_solutions_late += 1;
            return;
        }
        let Some(position) = self.gps.position_at(fix.t) else {
            self.counters.star_solutions_without_position += 1;
            return;
        };
        let mut equatorial_from_camera = fix.attitude.equatorial_from_camera();
        if let Some(alignment) = self.settings.camera_alignment_rad.get(&fix.camera) {
            // equatorial_from_camera0 = equatorial_from_cameraN · camera0_from_cameraNᵀ.
            equatorial_from_camera *= camera0_from_camera1(*alignment).inverse();
        }
        let pointing = horizontal_of(&equatorial_from_camera, &position.observer, fix.t);
        let c_el = pointing.el_rad.cos().max(MIN_COS_EL);
        let cos_dec = fix.attitude.dec_rad.cos();
        let sigma_sky_rad = (fix.sigma_dec_rad.hypot(fix.sigma_ra_rad * cos_dec)
            / std::f64::consts::SQRT_2)
            .max(self.settings.star_sigma_floor_rad)
            .hypot(position.sigma_rad);
        let now = self.odometer.now();
        let carried = now.since(&then);
        let (err_az, err_el) = self.carry_error(&carried, age_s, c_el);
        let sigma = [
            (sigma_sky_rad / c_el).hypot(err_az),
            sigma_sky_rad.hypot(err_el),
        ];
        let at_fix = [pointing.az_rad, pointing.el_rad];
        let carried_by = [carried.az_rad, carried.el_rad];
        let star = &mut self.channels[SensorId::StarCameras.index()];
        for i in 0..2 {
            if let Some(channel) = star[i].as_mut() {
                let restart = !channel.working(t);
                channel.update_with_sigma(t, at_fix[i] + carried_by[i], sigma[i], restart);
            }
        }
        self.roll_rad = pointing.roll_rad;
        self.counters.star_solutions_used += 1;
        self.learn_gyros(
            fix.t,
            [pointing.az_rad, pointing.el_rad],
            &then,
            sigma_sky_rad,
            c_el,
        );
        self.remeasure_offsets(fix.t, &then, at_fix, sigma_sky_rad, c_el);
    }

    /// A pair of solutions (the previous one and this, at `t_fix` with `at_fix` = [az, el]
    /// and the odometers `then`) as a measurement for the gyro fit.
    fn learn_gyros(
        &mut self,
        t_fix: Timestamp,
        at_fix: [f64; 2],
        then: &OdometerReading,
        sigma_sky_rad: f64,
        c_el: f64,
    ) {
        if let (Some((t_last, at_last, odo_last)), Some(fit)) =
            (self.last_fix, self.gyro_fit.as_mut())
        {
            let dt_s = t_fix.seconds_since(t_last);
            let raw = [
                then.raw_az_rad - odo_last.raw_az_rad,
                then.raw_el_rad - odo_last.raw_el_rad,
            ];
            let truth = [
                wrap_pi(at_fix[0] - at_last[0] - raw[0]) + raw[0],
                at_fix[1] - at_last[1],
            ];
            // Two solutions' errors, the random walk between them, and what differs
            // between solutions beyond their own σ's (camera 1's alignment is known to
            // ~10″ per axis before flight).
            let walk_rad = self.settings.arw_rad_sqrt_s * dt_s.abs().sqrt();
            let sky_rad = (std::f64::consts::SQRT_2 * sigma_sky_rad)
                .hypot(walk_rad)
                .hypot(PAIR_FLOOR_RAD);
            if fit.update(raw, truth, [sky_rad / c_el, sky_rad], dt_s) {
                self.counters.gyro_fit_updates += 1;
            } else {
                self.counters.gyro_fit_rejected = fit.rejected;
            }
        }
        self.last_fix = Some((t_fix, at_fix, *then));
    }

    /// The gyros' error over a stretch they carried an angle.
    fn carry_error(&self, carried: &OdometerReading, dt_s: f64, c_el: f64) -> (f64, f64) {
        let [az, el] = self.gyro_error(
            [carried.raw_az_rad, carried.raw_el_rad],
            [carried.az_travel_rad, carried.el_travel_rad],
            dt_s,
            c_el,
        );
        (az, el)
    }

    /// Each coarse sensor's offset re-measured: its readings within the offset window of
    /// the solution's mid-exposure `t_fix`, each minus the solution carried to the
    /// reading's time by the gyros, averaged by their σ's; then averaged into the offset
    /// filter. The stream moves with its offset (its readings were taken off with the old).
    fn remeasure_offsets(
        &mut self,
        t_fix: Timestamp,
        then: &OdometerReading,
        at_fix: [f64; 2],
        sigma_sky_rad: f64,
        c_el: f64,
    ) {
        let window_ns = (self.settings.offset_window_s * 1e9) as u64;
        let lo = t_fix.as_nanos().saturating_sub(window_ns);
        let hi = t_fix.as_nanos().saturating_add(window_ns);
        let sigma_fix = [sigma_sky_rad / c_el, sigma_sky_rad];
        for id in SensorId::ALL {
            if id == SensorId::StarCameras {
                continue;
            }
            for i in 0..2 {
                let Some(channel) = self.channels[id.index()][i].as_ref() else {
                    continue;
                };
                let angle = channel.angle;
                let r2 = channel.reading_sigma_rad * channel.reading_sigma_rad;
                let (mut sum_w, mut sum_w2, mut sum_wd, mut reference) = (0.0, 0.0, 0.0, None);
                let mut sum_err = 0.0;
                for (t_r, z) in channel.history.iter() {
                    if t_r.as_nanos() < lo || t_r.as_nanos() > hi {
                        continue;
                    }
                    let Some(at_reading) = self.odometer.at(*t_r) else {
                        continue;
                    };
                    let carried = at_reading.since(then);
                    let shift = [carried.az_rad, carried.el_rad][i];
                    let measured = angle.difference(*z, at_fix[i] + shift);
                    let reference = *reference.get_or_insert(measured);
                    let (err_az, err_el) =
                        self.carry_error(&carried, t_r.seconds_since(t_fix), c_el);
                    let err = [err_az, err_el][i];
                    let w = 1.0 / (r2 + err * err);
                    sum_w += w;
                    sum_w2 += w * w;
                    sum_wd += w * angle.difference(measured, reference);
                    sum_err += w * err;
                }
                let Some(reference) = reference else {
                    continue;
                };
                // The readings' white errors average down; the gyros' carry error and the
                // solution's own do not.
                let mean_err = sum_err / sum_w;
                let white = (r2 * sum_w2).sqrt() / sum_w;
                let sigma = white.hypot(mean_err).hypot(sigma_fix[i]);
                let measured = reference + sum_wd / sum_w;
                if let Some(channel) = self.channels[id.index()][i].as_mut() {
                    let before = channel.offset.value_rad;
                    channel.offset.update(angle, t_fix, measured, sigma);
                    let moved = channel.offset.value_rad - before;
                    channel.value_rad = angle.normalise(channel.value_rad - moved);
                    self.counters.offset_updates += 1;
                }
            }
        }
    }

    /// The gondola's az and el: the average of the working streams weighted by their
    /// σ's (stream and offset), or the previous average carried on when none works.
    fn combine(&mut self, t: Timestamp) {
        for i in 0..2 {
            let angle = if i == 0 {
                Angle::Azimuth
            } else {
                Angle::Elevation
            };
            let mut reference = self.gondola[i].started.then_some(self.gondola[i].value_rad);
            let (mut sum_w, mut sum_wd) = (0.0, 0.0);
            for (s, sensor) in self.channels.iter().enumerate() {
                let used = match &sensor[i] {
                    Some(c) if c.working(t) => {
                        let var = c.sigma_rad * c.sigma_rad + c.offset.variance_rad2;
                        let w = 1.0 / var.max(1e-30);
                        let r = *reference.get_or_insert(c.value_rad);
                        sum_w += w;
                        sum_wd += w * angle.difference(c.value_rad, r);
                        true
                    }
                    _ => false,
                };
                self.used[s][i] = used;
            }
            if sum_w > 0.0
                && let Some(r) = reference
            {
                self.gondola[i] = Gondola {
                    value_rad: angle.normalise(r + sum_wd / sum_w),
                    sigma_rad: sum_w.sqrt().recip(),
                    started: true,
                };
            } else if self.gondola[i].started {
                self.gondola[i].value_rad = angle.normalise(self.gondola[i].value_rad);
            }
        }
    }

    fn horizontal(&self) -> Option<Horizontal> {
        let [az, el] = self.gondola;
        (az.started && el.started).then_some(Horizontal {
            az_rad: az.value_rad,
            el_rad: el.value_rad,
            sigma_az_rad: az.sigma_rad,
            sigma_el_rad: el.sigma_rad,
            roll_rad: self.roll_rad,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::astro::{HorizontalPointing, attitude_from_horizontal};
    use crate::model::attitude::Attitude;
    use crate::model::units::{arcsec_to_rad, deg_to_rad, rad_to_deg};

    fn t(s: f64) -> Timestamp {
        Timestamp::parse_utc("2012-12-29T18:00:00Z")
            .and_then(|t0| t0.offset_by_s(s))
            .expect("time")
    }

    /// Defaults, no lag, and no bias or random walk in the error model, so that with
    /// the gyros at rest the streams' σ's stay put (to the fit's floor).
    fn quiet_settings(use_star_cameras: bool) -> Settings {
        let mut s = Settings::defaults().expect("defaults");
        s.use_star_cameras = use_star_cameras;
        s.readout_lag_s = 0.0;
        s.bias_sigma_rad_s = 0.0;
        s.arw_rad_sqrt_s = 0.0;
        s
    }

    fn reading(angle: Angle, value_rad: f64) -> CoarseReading {
        match angle {
            Angle::Azimuth => CoarseReading {
                az_rad: Some(value_rad),
                el_rad: None,
                valid: true,
            },
            Angle::Elevation => CoarseReading {
                az_rad: None,
                el_rad: Some(value_rad),
                valid: true,
            },
        }
    }

    #[test]
    fn each_coarse_sensor_update_starts_then_averages_its_stream() {
        for kind in CoarseSensorKind::ALL {
            let id = SensorId::of(kind);
            let angle = id.primary();
            let mut settings = quiet_settings(false);
            let offset_rad = deg_to_rad(0.7);
            if let Some(s) = settings.sensors.get_mut(kind.name()) {
                s.offset_rad = offset_rad;
            }
            let sigma_rad = settings.sensor(kind).expect("sensor").sigma_rad;
            let mut e = RealtimeEstimator::new(settings).expect("estimator");
            let value_rad = if angle == Angle::Azimuth { 1.0 } else { 0.9 };
            e.push_coarse(t(0.0), kind, reading(angle, value_rad));
            e.step(t(0.0), [0.0; 3]);
            let c = e.channel(id, angle).expect("started");
            assert!(
                (c.value_rad - (value_rad - offset_rad)).abs() < 1e-12,
                "{kind:?}"
            );
            assert!((c.sigma_rad - sigma_rad).abs() < 1e-15, "{kind:?}");
            assert!(
                c.working && c.used && e.estimate().used.contains(id),
                "{kind:?}"
            );
            // Alone, the sensor is the gondola's angle.
            let other = if angle == Angle::Azimuth {
                Angle::Elevation
            } else {
                Angle::Azimuth
            };
            assert!(e.channel(id, other).is_none(), "{kind:?}");
            assert!(e.estimate().horizontal.is_none(), "one angle only");
            for k in 1..10 {
                e.step(t(0.01 * f64::from(k)), [0.0; 3]);
            }
            // Equal σ's: the second reading moves the stream half-way.
            let step_rad = 0.5 * sigma_rad;
            e.push_coarse(t(0.1), kind, reading(angle, value_rad + step_rad));
            e.step(t(0.1), [0.0; 3]);
            let c = e.channel(id, angle).expect("started");
            let moved = (c.value_rad - (value_rad - offset_rad)) / step_rad;
            assert!((moved - 0.5).abs() < 1e-3, "{kind:?}: moved {moved}");
            assert!(
                (c.sigma_rad / (sigma_rad / 2f64.sqrt()) - 1.0).abs() < 1e-3,
                "{kind:?}"
            );
            // It stops working when its readings stop or say they are not valid.
            e.push_coarse(t(0.2), kind, CoarseReading::INVALID);
            for k in 11..200 {
                e.step(t(0.01 * f64::from(k)), [0.0; 3]);
            }
            let c = e.channel(id, angle).expect("started");
            assert!(!c.working && !c.used, "{kind:?}");
            assert!(e.counters().coarse_invalid == 1, "{kind:?}");
        }
    }

    #[test]
    fn the_dgps_second_angle_starts_its_own_stream() {
        let mut e = RealtimeEstimator::new(quiet_settings(false)).expect("estimator");
        e.push_coarse(
            t(0.0),
            CoarseSensorKind::Dgps,
            CoarseReading {
                az_rad: Some(2.0),
                el_rad: Some(0.95),
                valid: true,
            },
        );
        e.step(t(0.0), [0.0; 3]);
        let el = e.channel(SensorId::Dgps, Angle::Elevation).expect("el");
        assert!((el.value_rad - 0.95).abs() < 1e-12 && el.offset_rad == 0.0);
        let h = e.estimate().horizontal.expect("az and el");
        assert!((h.az_rad - 2.0).abs() < 1e-12 && (h.el_rad - 0.95).abs() < 1e-12);
    }

    #[test]
    fn gyro_rates_carry_the_streams_between_readings() {
        let mut e = RealtimeEstimator::new(quiet_settings(false)).expect("estimator");
        let el_rad = deg_to_rad(54.0);
        e.push_coarse(
            t(0.0),
            CoarseSensorKind::Magnetometer,
            reading(Angle::Azimuth, 1.0),
        );
        e.push_coarse(
            t(0.0),
            CoarseSensorKind::ElevationEncoder,
            reading(Angle::Elevation, el_rad),
        );
        // Turning in azimuth at 1°/s about the vertical: ω = −az'·(0, sin el, cos el)
        // in camera axes at roll 0 (no GPS: the Earth's rotation is left out).
        let rate = deg_to_rad(1.0);
        let omega = [0.0, -rate * el_rad.sin(), -rate * el_rad.cos()];
        // The first sample's rate is read before any elevation is known: count from
        // the second.
        e.step(t(0.0), omega);
        e.step(t(0.01), omega);
        let az0_rad = e.estimate().horizontal.expect("horizontal").az_rad;
        for k in 2..=101 {
            e.step(t(0.01 * f64::from(k)), omega);
        }
        let h = e.estimate().horizontal.expect("horizontal");
        // 1 s at 1°/s is 1° of azimuth; the elevation stays.
        let az_deg = rad_to_deg(h.az_rad - az0_rad);
        assert!((az_deg - 1.0).abs() < 1e-6, "az moved {az_deg}°");
        let encoder = e
            .channel(SensorId::ElevationEncoder, Angle::Elevation)
            .expect("encoder");
        assert!((encoder.value_rad - el_rad).abs() < 1e-9);
    }

    #[test]
    fn a_star_camera_solution_resets_the_estimate_and_remeasures_the_offsets() {
        let mut settings = quiet_settings(true);
        let preflight_deg = 4.5;
        if let Some(m) = settings.sensors.get_mut("magnetometer") {
            m.offset_rad = deg_to_rad(preflight_deg);
        }
        let mut e = RealtimeEstimator::new(settings).expect("estimator");
        let observer = Observer::from_deg(-77.85, 166.67, 35_000.0);
        e.push_gps(t(0.0), observer);
        let truth = HorizontalPointing {
            az_rad: 1.0,
            el_rad: deg_to_rad(54.0),
            roll_rad: 0.0,
        };
        let true_offset_rad = deg_to_rad(3.0);
        let fix = StarCameraSolution {
            t: t(1.0),
            publish_time: t(2.5),
            camera: 0,
            attitude: attitude_from_horizontal(&truth, &observer, t(1.0)),
            sigma_ra_rad: arcsec_to_rad(1.5) / truth.el_rad.cos(),
            sigma_dec_rad: arcsec_to_rad(1.5),
            sigma_roll_rad: arcsec_to_rad(48.0),
        };
        e.push_star_camera(fix);
        // A solution published after the latency limit is dropped.
        e.push_star_camera(StarCameraSolution {
            t: t(0.0),
            publish_time: t(40.0),
            ..fix
        });
        for k in 0..=300 {
            let tk = t(0.01 * f64::from(k));
            if k % 20 == 0 {
                e.push_coarse(
                    tk,
                    CoarseSensorKind::Magnetometer,
                    reading(Angle::Azimuth, truth.az_rad + true_offset_rad),
                );
            }
            if k % 10 == 0 {
                e.push_coarse(
                    tk,
                    CoarseSensorKind::ElevationEncoder,
                    reading(Angle::Elevation, truth.el_rad + deg_to_rad(0.5)),
                );
            }
            e.step(tk, [0.0; 3]);
            if k < 250 {
                assert!(!e.estimate().used.contains(SensorId::StarCameras));
            }
        }
        assert_eq!(e.counters().star_solutions_used, 1);
        let star = e
            .channel(SensorId::StarCameras, Angle::Azimuth)
            .expect("star");
        // At rest in inertial space the gondola turns with the sky: 15″/s at most.
        let tol_rad = arcsec_to_rad(40.0);
        assert!((star.value_rad - truth.az_rad).abs() < tol_rad, "{star:?}");
        let h = e.estimate().horizontal.expect("horizontal");
        assert!((h.az_rad - truth.az_rad).abs() < tol_rad, "{h:?}");
        assert!(e.estimate().used.contains(SensorId::StarCameras));
        assert!(h.sigma_az_rad < arcsec_to_rad(20.0), "σ {}", h.sigma_az_rad);
        // The magnetometer's offset is re-measured from 4.5° to (nearly) 3°, and its
        // stream moves with it.
        let mag = e
            .channel(SensorId::Magnetometer, Angle::Azimuth)
            .expect("magnetometer");
        let offset_deg = rad_to_deg(mag.offset_rad);
        assert!((offset_deg - 3.0).abs() < 0.1, "offset {offset_deg}°");
        assert!(
            (mag.value_rad - truth.az_rad).abs() < deg_to_rad(0.1),
            "{mag:?}"
        );
        // The encoder's too; the horizontal roll is the solution's.
        let enc = e
            .channel(SensorId::ElevationEncoder, Angle::Elevation)
            .expect("encoder");
        assert!((rad_to_deg(enc.offset_rad) - 0.5).abs() < 0.01, "{enc:?}");
        assert!(h.roll_rad.abs() < 1e-6);
        e.step(t(40.0), [0.0; 3]);
        assert_eq!(e.counters().star_solutions_late, 1);
    }

    #[test]
    fn without_star_cameras_solutions_are_ignored() {
        let mut e = RealtimeEstimator::new(quiet_settings(false)).expect("estimator");
        let fix = StarCameraSolution {
            t: t(0.0),
            publish_time: t(0.0),
            camera: 0,
            attitude: Attitude::new(1.0, -0.8, 0.0),
            sigma_ra_rad: 1e-5,
            sigma_dec_rad: 1e-5,
            sigma_roll_rad: 1e-4,
        };
        e.push_star_camera(fix);
        e.step(t(0.0), [0.0; 3]);
        assert_eq!(e.counters().star_solutions_ignored, 1);
        assert!(!e.has_sensor(SensorId::StarCameras));
        assert!(e.channel(SensorId::StarCameras, Angle::Azimuth).is_none());
    }
}

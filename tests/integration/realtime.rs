//! `gyrostar realtime` on simulated flights: the estimate against the truth with and
//! without star cameras (the 0.5° requirement), causality (a truncated flight gives the
//! same estimate up to its end), GPS dropouts, the wire types and the CLI, and (ignored)
//! the 2 h check. The estimator's speed is a benchmark: `benches/realtime.rs`.

use std::path::Path;
use std::sync::OnceLock;

use gyrostar::io::messages::{RealtimeAttitudeMsg, RealtimeSensorMsg};
use gyrostar::io::{LogFile, Provenance, topics};
use gyrostar::model::time::Timestamp;
use gyrostar::pipeline::realtime::{load_inputs, read_preflight, read_truth};
use gyrostar::pipeline::simulate::write_flight;
use gyrostar::realtime::estimator::{Estimate, RealtimeEstimator, SensorId};
use gyrostar::realtime::frame::GpsStatus;
use gyrostar::realtime::replay::{FlightInputs, replay};
use gyrostar::realtime::report::{Evaluator, Reference, Report};
use gyrostar::realtime::{RealtimeConfig, Settings};
use gyrostar::sim::config::SimConfig;

use crate::common::{gyrostar, temp_dir};

/// A simulated flight's inputs, settings and truth, in memory.
struct Flight {
    inputs: FlightInputs,
    settings: Settings,
    truth: Reference,
}

fn simulated_flight(duration_s: f64, seed: u64) -> Flight {
    let dir = temp_dir();
    let path = dir.path().join("flight.mcap");
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = duration_s;
    config.seed = seed;
    write_flight(&config, &path, &[], Provenance::default(), false).expect("simulate");
    load(&path)
}

fn load(path: &Path) -> Flight {
    let log = LogFile::open(path).expect("open");
    let config = RealtimeConfig::default();
    let preflight = read_preflight(&log, &config).expect("instrument");
    Flight {
        inputs: load_inputs(&log, &config).expect("inputs"),
        settings: config.settings(&preflight).expect("settings"),
        truth: read_truth(&log).expect("truth"),
    }
}

/// The 25-minute full-noise flight the default tier shares (seed 7).
fn flight() -> &'static Flight {
    static FLIGHT: OnceLock<Flight> = OnceLock::new();
    FLIGHT.get_or_init(|| simulated_flight(1500.0, 7))
}

fn settings_with_star_cameras(flight: &Flight, on: bool) -> Settings {
    Settings {
        use_star_cameras: on,
        ..flight.settings.clone()
    }
}

/// Runs the estimator over `inputs`, keeping every estimate.
fn run(inputs: &FlightInputs, settings: Settings) -> Vec<Estimate> {
    let mut estimator = RealtimeEstimator::new(settings).expect("estimator");
    let mut out = Vec::with_capacity(inputs.gyro.len());
    replay(inputs, &mut estimator, |e| -> Result<(), ()> {
        out.push(*e.estimate());
        Ok(())
    })
    .expect("replay");
    out
}

fn evaluate(flight: &Flight, settings: Settings, case: &str) -> Report {
    let mut estimator = RealtimeEstimator::new(settings).expect("estimator");
    let mut evaluator = Evaluator::new(flight.truth.clone(), 60.0);
    replay(&flight.inputs, &mut estimator, |e| -> Result<(), ()> {
        evaluator.observe(e);
        Ok(())
    })
    .expect("replay");
    evaluator.report(case, "truth")
}

#[test]
fn with_star_cameras_the_estimate_is_within_half_a_degree_and_without_it_is_reported() {
    let flight = flight();
    let with = evaluate(flight, settings_with_star_cameras(flight, true), "with");
    let without = evaluate(flight, settings_with_star_cameras(flight, false), "without");
    let sky = with.equatorial.as_ref().expect("equatorial");
    let horizontal = with.horizontal.as_ref().expect("horizontal");
    assert!(
        sky.total_rms_deg < 0.5 && horizontal.total_rms_deg < 0.5 && with.meets_requirement,
        "with star cameras: {:.3}° on the sky, {:.3}° in az/el",
        sky.total_rms_deg,
        horizontal.total_rms_deg
    );
    assert!(
        sky.coverage > 0.999,
        "estimate on {:.3} of the samples",
        sky.coverage
    );
    let sky_without = without.equatorial.as_ref().expect("equatorial");
    assert!(sky_without.samples > 0 && sky_without.total_rms_deg.is_finite());
    // The star cameras help.
    assert!(
        sky.total_rms_deg < sky_without.total_rms_deg,
        "with {:.3}°, without {:.3}°",
        sky.total_rms_deg,
        sky_without.total_rms_deg
    );
    // Fig. 2: every coarse sensor has its histogram and coverage; the sun sensor sees
    // the sun only part of the time, the dGPS drops out.
    for report in [&with, &without] {
        let names: Vec<&str> = report.sensors.iter().map(|s| s.sensor.as_str()).collect();
        for name in [
            "magnetometer",
            "sun_sensor",
            "clinometer",
            "dgps",
            "elevation_encoder",
        ] {
            assert!(names.contains(&name), "{name} missing from {names:?}");
        }
        for s in &report.sensors {
            let axes: Vec<_> = [&s.cross_elevation, &s.elevation]
                .into_iter()
                .flatten()
                .collect();
            let counted: u64 = axes.iter().map(|a| a.samples).sum();
            assert!(counted > 0 || s.coverage == 0.0, "{}", s.sensor);
            for a in axes {
                let h = &a.histogram;
                let total: u64 = h.counts.iter().sum::<u64>() + h.below + h.above;
                assert_eq!(total, a.samples, "{}", s.sensor);
            }
        }
        let sun = report
            .sensors
            .iter()
            .find(|s| s.sensor == "sun_sensor")
            .expect("sun");
        assert!(sun.coverage < 0.9, "sun sensor coverage {}", sun.coverage);
    }
    assert!(!without.sensors.iter().any(|s| s.sensor == "star_cameras"));
}

#[test]
fn the_estimate_is_causal() {
    let flight = flight();
    let full = run(&flight.inputs, flight.settings.clone());
    // Cut at a few times, one just after a solution was published (its mid-exposure
    // earlier): the estimate up to the cut must not change, bit for bit.
    let publish = flight.inputs.star.get(5).expect("solutions").publish_time;
    let just_before = Timestamp::from_nanos(publish.as_nanos() - 1);
    let cuts = [
        publish,
        just_before,
        flight.inputs.gyro[30_000].0,
        flight.inputs.gyro[flight.inputs.gyro.len() / 2].0,
    ];
    for cut in cuts {
        let truncated = run(&flight.inputs.truncated_at(cut), flight.settings.clone());
        assert!(!truncated.is_empty());
        assert_eq!(truncated.len(), full.iter().filter(|e| e.t <= cut).count());
        for (a, b) in truncated.iter().zip(&full) {
            assert!(
                same_estimate(a, b),
                "at {} (cut {cut}): {a:?} vs {b:?}",
                a.t
            );
        }
    }
}

/// Bit-for-bit equality (causality is exact, not approximate).
fn same_estimate(a: &Estimate, b: &Estimate) -> bool {
    let bits = |e: &Estimate| {
        let h = e.horizontal.map(|h| {
            [
                h.az_rad,
                h.el_rad,
                h.sigma_az_rad,
                h.sigma_el_rad,
                h.roll_rad,
            ]
            .map(f64::to_bits)
        });
        let q = e
            .equatorial
            .map(|q| [q.ra_rad, q.dec_rad, q.sigma_ra_rad, q.sigma_dec_rad].map(f64::to_bits));
        (e.t, h, q, e.gps, e.gps_age_s.to_bits(), e.used)
    };
    bits(a) == bits(b)
}

#[test]
fn a_gps_dropout_is_reported_and_the_estimate_carries_on() {
    let flight = flight();
    let t0 = flight.inputs.gyro[0].0;
    let at = |s: f64| t0.offset_by_s(s).expect("time");
    let (from, to) = (at(400.0), at(1000.0));
    let inputs = flight.inputs.without_gps_between(from, to);
    let estimates = run(&inputs, flight.settings.clone());
    let status_at = |s: f64| {
        let t = at(s);
        estimates
            .iter()
            .find(|e| e.t >= t)
            .map(|e| (e.gps, e.equatorial.is_some()))
            .expect("sample")
    };
    assert_eq!(status_at(300.0), (GpsStatus::Ok, true));
    assert_eq!(status_at(700.0), (GpsStatus::DeadReckoning, true));
    assert_eq!(status_at(1100.0), (GpsStatus::Ok, true));
    // Still within the requirement through the dropout.
    let mut estimator = RealtimeEstimator::new(flight.settings.clone()).expect("estimator");
    let mut evaluator = Evaluator::new(flight.truth.clone(), 60.0);
    replay(&inputs, &mut estimator, |e| -> Result<(), ()> {
        evaluator.observe(e);
        Ok(())
    })
    .expect("replay");
    assert_eq!(estimator.gps().dropouts, 1);
    assert!((estimator.gps().dropout_s - 600.0).abs() < 2.0);
    let report = evaluator.report("dropout", "truth");
    let sky = report.equatorial.expect("equatorial");
    assert!(sky.total_rms_deg < 0.5, "{:.3}°", sky.total_rms_deg);
    // With no GPS at all: az/el, but no equatorial output, and it says so.
    let no_gps = FlightInputs {
        gps: Vec::new(),
        ..flight.inputs.truncated_at(at(120.0))
    };
    let estimates = run(&no_gps, flight.settings.clone());
    let last = estimates.last().expect("samples");
    assert!(last.horizontal.is_some() && last.equatorial.is_none());
    assert_eq!(last.gps, GpsStatus::None);
}

#[test]
fn the_realtime_wire_types_are_in_the_catalogue() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/channels.md"))
        .expect("docs/channels.md");
    for topic in topics::realtime_catalogue() {
        let documented = doc.contains(&format!("`{topic}`"))
            || (topic.starts_with("/realtime/sensor/")
                && doc.contains("`/realtime/sensor/<name>`"));
        assert!(documented, "{topic} not in docs/channels.md");
    }
    assert!(
        doc.contains("`gyrostar.RealtimeAttitude`") && doc.contains("`gyrostar.RealtimeSensor`")
    );
    for id in SensorId::ALL {
        assert!(topics::realtime_catalogue().contains(&topics::realtime_sensor(id.name())));
    }
}

#[test]
fn the_cli_writes_the_streams_and_reports_against_the_truth() {
    let dir = temp_dir();
    let flight_path = dir.path().join("flight.mcap");
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = 240.0;
    config.seed = 3;
    write_flight(&config, &flight_path, &[], Provenance::default(), false).expect("simulate");
    let rt_path = dir.path().join("rt.mcap");
    let config_path = dir.path().join("rt.json");
    std::fs::write(&config_path, r#"{"output": {"sensor_every_samples": 10}}"#).expect("write");
    let out = gyrostar(&[
        "realtime",
        flight_path.to_str().expect("utf-8"),
        "-o",
        rt_path.to_str().expect("utf-8"),
        "--config",
        config_path.to_str().expect("utf-8"),
        "--truth",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let reports = json["report"].as_array().expect("reports");
    assert_eq!(reports.len(), 2);
    assert_eq!(reports[0]["case"], "with star cameras");
    assert_eq!(reports[1]["case"], "without star cameras");
    assert!(reports[1]["equatorial"]["total_rms_deg"].as_f64().is_some());
    assert!(
        json["notes"]
            .as_array()
            .expect("notes")
            .iter()
            .any(|n| n.as_str().is_some_and(|s| s.contains("identity")))
    );

    let log = LogFile::open(&rt_path).expect("open output");
    let attitude = log
        .read_topic::<RealtimeAttitudeMsg>(topics::REALTIME_ATTITUDE, None)
        .expect("attitude");
    let samples = (240.0 * 100.16_f64).round() as usize;
    assert!(
        attitude.len() + 5 >= samples,
        "{} of {samples}",
        attitude.len()
    );
    assert!(
        attitude
            .iter()
            .all(|m| m.log_time.as_nanos() > 1_000_000_000_000_000_000)
    );
    let last = &attitude.last().expect("messages").message;
    assert!(last.ra_rad.is_some() && last.gps == "ok" && !last.sensors_used.is_empty());
    let encoder = log
        .read_topic::<RealtimeSensorMsg>(&topics::realtime_sensor("elevation_encoder"), None)
        .expect("encoder stream");
    assert!(
        (encoder.len() as f64 - samples as f64 / 10.0).abs() < 3.0,
        "{}",
        encoder.len()
    );
    let e = &encoder.last().expect("messages").message;
    assert!(e.el_rad.is_some() && e.az_rad.is_none() && e.working && e.offset_el_rad.is_some());
    let record = log
        .metadata("realtime")
        .expect("metadata")
        .expect("realtime record");
    assert!(
        record.contains_key("coarse.dgps.az_offset_rad"),
        "{record:?}"
    );

    // --no-star-cameras: the star-camera stream is not written.
    let rt2 = dir.path().join("rt2.mcap");
    let out = gyrostar(&[
        "realtime",
        flight_path.to_str().expect("utf-8"),
        "-o",
        rt2.to_str().expect("utf-8"),
        "--no-star-cameras",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("0 solutions used"), "{text}");
    let topics_written = LogFile::open(&rt2).expect("open").topics().expect("topics");
    assert!(!topics_written.contains(&topics::realtime_sensor("star_cameras")));

    // A bad config names the field; a missing flight names the file.
    std::fs::write(&config_path, r#"{"dgps": {"sigma_deg": -1}}"#).expect("write");
    let out = gyrostar(&[
        "realtime",
        flight_path.to_str().expect("utf-8"),
        "--truth",
        "--config",
        config_path.to_str().expect("utf-8"),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("dgps.sigma_deg"),
        "{err}"
    );
    let out = gyrostar(&["realtime", "/nonexistent/flight.mcap", "--truth"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("/nonexistent/flight.mcap"),
        "{err}"
    );
}

/// The acceptance check on a 2 h LD flight (`cargo test --release -- --ignored`).
#[test]
#[ignore = "2 h flight: run with --ignored"]
fn two_hour_ld_flight_meets_the_requirement_with_star_cameras() {
    let flight = simulated_flight(7200.0, 1);
    let with = evaluate(
        &flight,
        settings_with_star_cameras(&flight, true),
        "with star cameras",
    );
    let without = evaluate(
        &flight,
        settings_with_star_cameras(&flight, false),
        "without star cameras",
    );
    print!(
        "{}",
        gyrostar::realtime::report::render_text(&[with.clone(), without])
    );
    let sky = with.equatorial.expect("equatorial");
    assert!(sky.total_rms_deg < 0.5, "{:.3}°", sky.total_rms_deg);
}

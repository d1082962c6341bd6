//! The graded terrains: each a function of the world cell, deterministic for its seed, with the
//! heights its spec says; `rough:1.5cm` is today's `rough` bit for bit; every engine stands and
//! walks on each.

use sim::{Engine, Sim, Terrain};

fn corners(t: &Terrain, n: i64) -> Vec<f64> {
    let mut v = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            v.push(t.corner_height(i, j));
        }
    }
    v
}

#[test]
fn every_spec_is_what_it_says_and_the_same_for_its_seed() {
    for spec in ["rough:1cm", "tiles:0.5cm", "pavement:1.5cm"] {
        let a = Terrain::named(spec, 4).unwrap();
        assert_eq!(
            corners(&a, 60),
            corners(&Terrain::named(spec, 4).unwrap(), 60),
            "{spec}"
        );
        assert_ne!(
            corners(&a, 60),
            corners(&Terrain::named(spec, 5).unwrap(), 60),
            "{spec}"
        );
    }
    // rough:H: corners within ±H, filling it.
    let h = corners(&Terrain::named("rough:1cm", 2).unwrap(), 40);
    let (lo, hi) = h
        .iter()
        .fold((1.0f64, -1.0f64), |(l, u), &x| (l.min(x), u.max(x)));
    assert!(
        lo >= -0.01 && hi <= 0.01 && lo < -0.009 && hi > 0.009,
        "{lo} {hi}"
    );
    // tiles:H: 20 cm tiles (5 corners of 4 cm), flat within, each its own height within ±H.
    let t = Terrain::named("tiles:0.5cm", 2).unwrap();
    assert_eq!(t.cell(), Some(0.04));
    for (ti, tj) in [(0, 0), (3, -2), (-5, 7)] {
        let base = t.corner_height(5 * ti, 5 * tj);
        assert!(base.abs() <= 0.005);
        for (di, dj) in [(0, 0), (4, 0), (0, 4), (4, 4), (2, 3)] {
            assert_eq!(
                t.corner_height(5 * ti + di, 5 * tj + dj),
                base,
                "one tile, one height"
            );
        }
    }
    let heights: Vec<f64> = (0..20).map(|k| t.corner_height(5 * k, 0)).collect();
    assert!(heights.windows(2).any(|w| w[0] != w[1]), "tiles differ");
    // pavement: smooth for 2 m along x, rough to ±H by 8 m.
    let p = Terrain::named("pavement:1.5cm", 2).unwrap();
    for j in -20..20 {
        assert_eq!(p.corner_height(30, j), 0.0, "x = 1.5 m is smooth");
        assert!(
            p.corner_height(100, j).abs() <= 0.0075 + 1e-12,
            "x = 5 m: half way"
        );
    }
    let far: Vec<f64> = (-40..40).map(|j| p.corner_height(200, j)).collect();
    assert!(far.iter().any(|h| h.abs() > 0.012), "x = 10 m: fully rough");
    // slope:DEG: rises tan(DEG) per metre along x, level along y.
    let s = Terrain::named("slope:5", 1).unwrap();
    let rise = s.corner_height(10, 3) - s.corner_height(0, 3);
    assert!((rise - 5f64.to_radians().tan()).abs() < 1e-12, "{rise}");
    assert_eq!(s.corner_height(4, -7), s.corner_height(4, 9));
}

#[test]
fn rough_of_one_and_a_half_centimetres_is_todays_rough_bit_for_bit() {
    for seed in [1, 3, 7] {
        let spec = Terrain::named("rough:1.5cm", seed).unwrap();
        assert_eq!(spec, Terrain::rough(seed));
        assert_eq!(Terrain::named("rough", seed).unwrap(), Terrain::rough(seed));
        let a: Vec<u64> = corners(&spec, 50).iter().map(|h| h.to_bits()).collect();
        let b: Vec<u64> = corners(&Terrain::rough(seed), 50)
            .iter()
            .map(|h| h.to_bits())
            .collect();
        assert_eq!(a, b);
    }
}

#[test]
fn a_bad_spec_is_refused_naming_what_was_expected() {
    for bad in [
        "rough:deep",
        "rough:2",
        "tiles:-1cm",
        "slope",
        "slope:60",
        "flat:1cm",
        "sand",
    ] {
        let e = Terrain::named(bad, 1).unwrap_err().to_string();
        assert!(
            e.contains(bad) && e.contains("rough:1.5cm") && e.contains("slope:DEG"),
            "{e}"
        );
    }
}

#[test]
fn every_engine_stands_on_each_ground_and_the_tripod_walks_on_the_gentle_ones() {
    for engine in Engine::built() {
        for spec in ["tiles:0.5cm", "rough:0.5cm", "pavement", "slope:3"] {
            let terrain = Terrain::named(spec, 2).unwrap();
            let mut sim = Sim::with_engine(&sim_robot(), terrain, engine).unwrap();
            let start = sim.body_state();
            let mut v = [0.0; 18];
            for _ in 0..2000 {
                sim::tripod::command(sim.time(), &mut v);
                sim.step_command(&v);
            }
            let end = sim.body_state();
            let forward = end.position[0] - start.position[0];
            assert!(forward > 1.0, "{engine} on {spec}: {forward:.2} m in 20 s");
            assert!(
                end.tilt < 0.5,
                "{engine} on {spec}: upright ({:.2} rad)",
                end.tilt
            );
        }
    }
}

fn sim_robot() -> hal::robot::RobotFile {
    hal::robot::RobotFile::open(hal::robot::DEFAULT).unwrap().0
}

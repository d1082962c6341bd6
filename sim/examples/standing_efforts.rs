//! What each engine this build has reports for the robot standing (1 s settled, then 1 s at the
//! standing pose): the body's height, leg L1's joint efforts and its foot's contact force, and
//! the load all feet carry — on flat ground and on an almost flat heightfield (`rough:0.1mm`),
//! where rapier's reconstructed efforts lose the ground's force (docs/DESIGN.md §4).
//!
//! ```sh
//! cargo run --release -p sim --example standing_efforts [--features mujoco]
//! ```

fn main() {
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).expect("shipped robot");
    for engine in sim::Engine::built() {
        for spec in ["flat", "rough:0.1mm"] {
            let terrain = sim::Terrain::named(spec, 1).expect("a terrain spec");
            let mut sim = sim::Sim::with_engine(&robot, terrain, engine).expect("built engine");
            for _ in 0..100 {
                sim.step(&robot.standing_pose());
            }
            let efforts: Vec<String> = (0..3)
                .map(|n| format!("{:+.3}", sim.joint_state(n).effort))
                .collect();
            let foot = sim.foot_contact(0).map_or("none".into(), |c| {
                format!(
                    "({:+.2}, {:+.2}, {:+.2}) N",
                    c.force[0], c.force[1], c.force[2]
                )
            });
            let load: f64 = (0..robot.legs.len())
                .filter_map(|leg| sim.foot_contact(leg))
                .map(|c| c.force[2])
                .sum();
            println!(
                "{engine} on {spec}: body at {:.4} m; L1 coxa/femur/tibia {} N·m; L1 foot {foot}; feet carry {load:.2} N",
                sim.body_state().position[2],
                efforts.join(" / ")
            );
        }
    }
}

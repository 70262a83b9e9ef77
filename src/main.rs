//! `dfps-nav`: the workstation CLI (simulator benchmarks, training, evaluation, replay, demo).

fn main() {
    println!("dfps-nav");
}

use dorsal_drivers::recording::SessionReader;
fn main() {
    for p in std::env::args().skip(1) {
        let r = SessionReader::open(&p).unwrap();
        let hs = r.hand_states().unwrap();
        let cs = r.commands().unwrap();
        let gaps = |ts: Vec<f64>| { let mut g: Vec<(f64,f64)> = ts.windows(2).map(|w| (w[1]-w[0], w[0])).collect(); g.sort_by(|a,b| b.0.total_cmp(&a.0)); g.truncate(3); g };
        println!("{p}\n  hand gaps {:?}\n  cmd gaps {:?}", gaps(hs.iter().map(|h| h.timestamp.as_secs()).collect()), gaps(cs.iter().map(|c| c.timestamp.as_secs()).collect()));
    }
}

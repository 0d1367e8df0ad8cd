//! Writes a contact sheet (colour | depth | lines and points) of a few frames of a sequence:
//! `cargo run -p structmdc-synth --release --example contact_sheet -- OUT.png [SEED] [SEQ] [WxH]`.

use structmdc_synth::{frame_tiles, random_sequence, synth_frame, SynthConfig};
use structmdc_viz::contact_sheet;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).cloned().unwrap_or_else(|| "contact_sheet.png".into());
    let seed: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let seq: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let (w, h) = match args.get(4) {
        Some(s) => {
            let (a, b) = s.split_once('x').ok_or("size must be WxH")?;
            (a.parse()?, b.parse()?)
        }
        None => (320, 240),
    };
    let cfg = SynthConfig { width: w, height: h, seed, ..SynthConfig::default() };
    let spec = random_sequence(seed, seq as u64);
    let rows: Vec<_> = [0usize, 13, 26, 39].iter().map(|&f| frame_tiles(&synth_frame(&spec, &cfg, seq, f), 0.2, 6.0)).collect();
    contact_sheet(&rows).save(&out)?;
    println!("wrote {out}");
    Ok(())
}

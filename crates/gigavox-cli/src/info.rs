//! `gigavox info`: what a store holds, from its metadata and brick statistics only.

use gigavox::producer::Producer;
use gigavox_store::producer::location;
use gigavox_store::{StoreOptions, StoreProducer};

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// Store folder or http(s):// URL.
    pub store: String,
}

pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    let p = StoreProducer::open_with(&args.store, &StoreOptions::default())?;
    let info = p.info();
    println!("store      {}", p.location());
    println!("name       {}", info.name);
    println!(
        "dims       {} x {} x {}",
        info.dims[0], info.dims[1], info.dims[2]
    );
    println!("dtype      {}", p.dtype());
    println!("spacing    {:?}", info.spacing);
    println!(
        "values     [{}, {}] normalised to [0, 1]",
        info.value_range[0], info.value_range[1]
    );
    println!("tree       {}", info.tree);
    println!("brick      {}³ (+1 border)", info.tree.brick_size);
    if !location::is_url(&args.store) {
        let bytes = gigavox_store::writer::dir_size(std::path::Path::new(&args.store));
        println!("on disk    {:.1} MB", bytes as f64 / 1e6);
    }
    println!("level  dims              bricks    empty  constant");
    for l in p.level_summaries() {
        let pct = |c: Option<usize>| match c {
            Some(c) => format!("{:>6.1}%", 100.0 * c as f64 / l.bricks.max(1) as f64),
            None => "      ?".into(),
        };
        println!(
            "{:>5}  {:<16}  {:>6}  {}   {}{}",
            l.store_level,
            format!("{}x{}x{}", l.dims[0], l.dims[1], l.dims[2]),
            l.bricks,
            pct(l.empty),
            pct(l.constant),
            if l.stored {
                ""
            } else {
                "  (synthesised in memory)"
            }
        );
    }
    Ok(())
}

//! `gigavox info`: what a store holds, from its metadata and brick statistics only; or the grids of an
//! OpenVDB file, from its headers and tree topology (no leaf values are decoded).

use gigavox::producer::Producer;
use gigavox_store::producer::location;
use gigavox_store::{StoreOptions, StoreProducer};

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// Store folder or http(s):// URL, or an OpenVDB file (.vdb) whose grids to list.
    pub store: String,
}

pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    let path = std::path::Path::new(&args.store);
    if gigavox_store::source::is_vdb(path) && !location::is_url(&args.store) {
        return vdb(path);
    }
    let p = StoreProducer::open_with(&args.store, &StoreOptions::default())?;
    let info = p.info();
    println!("store      {}", p.location());
    println!("name       {}", info.name);
    println!(
        "dims       {} x {} x {}",
        info.dims[0], info.dims[1], info.dims[2]
    );
    println!("dtype      {}", p.dtype());
    println!(
        "spacing    {:?}{}",
        info.spacing,
        p.unit().map(|u| format!(" {u}")).unwrap_or_default()
    );
    if let Some([lo, hi]) = p.window() {
        println!("window     [{lo}, {hi}] (the store's display window)");
    }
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

/// The grids of an OpenVDB file, one line each, and which one `render`/`convert` read by default.
fn vdb(path: &std::path::Path) -> anyhow::Result<()> {
    use gigavox_store::source::vdb::{self, Kind};
    let grids = vdb::list(path)?;
    println!("file       {}", path.display());
    println!("grids      {}", grids.len());
    println!(
        "{:<16} {:<28} {:<11} {:>12}  {:<34} voxel size",
        "name", "type", "class", "active", "bbox (index space)"
    );
    for g in &grids {
        let ty = format!(
            "{}{}{}",
            g.grid_type,
            if g.half { " (half)" } else { "" },
            if g.kind == Kind::Vector {
                " vector"
            } else {
                ""
            }
        );
        let bbox = match g.bbox {
            Some([lo, hi]) => format!("{lo:?}..{hi:?}"),
            None => "-".into(),
        };
        let active = g
            .active_voxels
            .map_or_else(|| "?".to_owned(), |n| n.to_string());
        let voxel = match &g.placement {
            Ok(p) => format!("{:?} origin {:?}", p.spacing, p.translation),
            Err(reason) => format!("unreadable: {reason}"),
        };
        println!(
            "{:<16} {:<28} {:<11} {:>12}  {:<34} {}",
            g.name,
            ty,
            g.class.to_string(),
            active,
            bbox,
            voxel
        );
    }
    let default = grids
        .iter()
        .filter(|g| matches!(g.kind, Kind::Scalar(_)))
        .find(|g| g.name == "density")
        .or_else(|| grids.iter().find(|g| matches!(g.kind, Kind::Scalar(_))));
    match default {
        Some(g) => println!("default    {} (choose another with --grid NAME)", g.name),
        None => println!("default    none: no float or double grid to render"),
    }
    Ok(())
}

use std::path::PathBuf;

use anyhow::Context;

use crate::cmd::compile::{LoadedNetwork, NetworkArgs};
use crate::common::{progress_bar, write_atomic, Done};

/// Compile a network file and run it on the emulated chip.
///
/// Writes to `--out DIR`: `spikes.csv` (step,population,neuron) and `spikes.json`, one
/// `probe-<label>.csv` per probe (u for `Current` probes, v for `Voltage` probes, 0/1 for `Spikes`)
/// plus `probes.json`, `raster.svg` (a spike raster, populations coloured), and
/// `utilization.txt`/`utilization.json` with the activity of the run. A progress bar shows on a
/// terminal (not with `--quiet`).
/// Prints the chip config, the model and the seed first. Exits 3 if the board runs out of a resource.
///
/// Example: `bmu run examples/networks/demo.ron --steps 200 --probe b_v --out runs/demo`
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub input: NetworkArgs,
    /// Steps to run (dt = the network's dt).
    #[arg(long)]
    pub steps: u64,
    /// Probes to record (labels from the network file); default: all.
    #[arg(long = "probe")]
    pub probes: Vec<String>,
    /// Output folder (created if missing). Default: `runs/<network name>`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads for stepping cores (default 1). Results never depend on it.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<Done> {
    let loaded = args.input.load()?;
    let LoadedNetwork { allocator, spec, chip_name, net, .. } = &loaded;
    for p in &args.probes {
        if !net.probes.iter().any(|q| &q.label == p) {
            let known: Vec<&str> = net.probes.iter().map(|q| q.label.as_str()).collect();
            anyhow::bail!(
                "--probe {p}: no probe with that label in {} (probes: {})",
                args.input.network.display(),
                known.join(", ")
            );
        }
    }
    let compiled = match loaded.compile(&args.input.network)? {
        Ok(c) => c,
        Err(done) => return Ok(done),
    };
    println!(
        "chip config: {chip_name} ('{}', {} chips of {} cores)",
        spec.name, spec.n_chips, spec.chip.cores_per_chip
    );
    println!(
        "model: network '{}' from {}: {} populations in {} blocks on {} cores ({}), dt = {} s",
        net.name,
        args.input.network.display(),
        net.populations.len(),
        compiled.blocks.len(),
        compiled.alloc.cores.len(),
        allocator.name(),
        net.dt
    );
    println!("seed: {}", net.seed);
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&net.name));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;

    let board_options =
        chip::BoardOptions { threads: args.threads, master_seed: net.seed, ..chip::BoardOptions::default() };
    let mut live = compiler::Live::start(compiled, &net, board_options)?;
    let selected: Vec<usize> = live
        .compiled
        .probes
        .iter()
        .enumerate()
        .filter(|(_, p)| args.probes.is_empty() || args.probes.contains(&p.label))
        .map(|(i, _)| i)
        .collect();
    let bar = progress_bar(args.steps, args.quiet, "run");
    let mut spike_rows: Vec<(u64, usize, usize)> = Vec::new();
    let mut probe_rows: Vec<Vec<Vec<i32>>> = vec![Vec::new(); selected.len()];
    let mut per_block_spikes = vec![0_u64; live.compiled.blocks.len()];
    // The raster numbers neurons population after population, in file order.
    let n_pops = live.compiled.population_labels.len();
    let mut pop_sizes = vec![0_usize; n_pops];
    for o in &live.compiled.origins {
        pop_sizes[o.population] = pop_sizes[o.population].max(o.stop);
    }
    let pop_first: Vec<usize> =
        pop_sizes.iter().scan(0, |acc, &n| Some(std::mem::replace(acc, *acc + n))).collect();
    let mut raster_spikes: Vec<report::SpikeEvent> = Vec::new();
    for step_index in 0..args.steps {
        let s = live.step(&[])?;
        for &(p, k) in &s.spikes {
            spike_rows.push((s.step, p, k));
            raster_spikes
                .push(report::SpikeEvent { time_step: step_index, neuron: (pop_first[p] + k) as u32 });
            if let Some(bi) =
                live.compiled.origins.iter().position(|o| o.population == p && k >= o.start && k < o.stop)
            {
                per_block_spikes[bi] += 1;
            }
        }
        let values = live.probe_values();
        for (j, &pi) in selected.iter().enumerate() {
            probe_rows[j].push(values[pi].clone());
        }
        bar.inc(1);
    }
    bar.finish_and_clear();

    let pops = &live.compiled.population_labels;
    let mut csv = String::from("step,population,neuron\n");
    for &(t, p, k) in &spike_rows {
        csv.push_str(&format!("{t},{},{k}\n", pops[p]));
    }
    write_atomic(&out.join("spikes.csv"), csv.as_bytes())?;
    let spikes_json: Vec<serde_json::Value> = spike_rows
        .iter()
        .map(|&(t, p, k)| serde_json::json!({"step": t, "population": pops[p], "neuron": k}))
        .collect();
    write_atomic(&out.join("spikes.json"), serde_json::to_string_pretty(&spikes_json)?.as_bytes())?;
    let mut probes_json = serde_json::Map::new();
    for (j, &pi) in selected.iter().enumerate() {
        let p = &live.compiled.probes[pi];
        let neurons: Vec<usize> = p.compartments.iter().map(|c| c.0).collect();
        let mut csv = format!(
            "step,{}\n",
            neurons.iter().map(|n| format!("{}[{n}]", p.population)).collect::<Vec<_>>().join(",")
        );
        for (t, row) in probe_rows[j].iter().enumerate() {
            csv.push_str(&format!(
                "{},{}\n",
                t + 1,
                row.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
            ));
        }
        write_atomic(&out.join(format!("probe-{}.csv", p.label)), csv.as_bytes())?;
        probes_json.insert(
            p.label.clone(),
            serde_json::json!({"kind": format!("{:?}", p.kind), "population": p.population, "neurons": neurons, "values": probe_rows[j]}),
        );
    }
    write_atomic(&out.join("probes.json"), serde_json::to_string_pretty(&probes_json)?.as_bytes())?;
    // The run's own activity feeds the energy estimate.
    let steps = args.steps.max(1) as f64;
    let activity = compiler::Activity {
        spikes_per_step: per_block_spikes.iter().map(|&n| n as f64 / steps).collect(),
        synaptic_updates_per_step: 0.0,
        description: format!("measured over {} steps of this run", args.steps),
    };
    let report = live.compiled.report(&activity);
    write_atomic(&out.join("utilization.txt"), report.text().as_bytes())?;
    write_atomic(&out.join("utilization.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    let n_neurons: usize = pop_sizes.iter().sum();
    let raster = report::SpikeRaster {
        title: format!("network '{}': spikes", net.name),
        n_neurons: n_neurons as u32,
        n_steps: args.steps,
        dt_ms: net.dt * 1000.0,
        spikes: raster_spikes,
        groups: pops
            .iter()
            .enumerate()
            .filter(|&(p, _)| pop_sizes[p] > 0)
            .map(|(p, label)| report::RasterGroup {
                label: label.clone(),
                first_neuron: pop_first[p] as u32,
                n_neurons: pop_sizes[p] as u32,
            })
            .collect(),
    };
    // An empty raster (no neurons or no steps) has nothing to draw; the CSV/JSON still say so.
    let raster_written = if n_neurons > 0 && args.steps > 0 {
        let svg = report::spike_raster_svg(&raster).map_err(|e| anyhow::anyhow!("raster.svg: {e}"))?;
        write_atomic(&out.join("raster.svg"), svg.as_bytes())?;
        ", raster.svg"
    } else {
        ""
    };
    println!(
        "{} spikes in {} steps; wrote {} (spikes.csv, spikes.json, probes.json, {} probe CSVs, utilization.txt/json{raster_written})",
        spike_rows.len(),
        args.steps,
        out.display(),
        selected.len()
    );
    Ok(Done::Ok)
}

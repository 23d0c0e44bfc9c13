//! `learning-oracle/1`: replays a learning-rule case under the profile it names, feeding the
//! engine the randomness the reference recorded, and compares every trajectory array bit for bit.
//! The arithmetic is all in `chip::learning`; this file only reads the case, drives the engine
//! step by step and answers its random draws from the record.

use crate::Outcome;

pub(crate) fn check(name: &str, text: &str) -> Outcome {
    match replay::check(text) {
        Ok(parts) => Outcome::pass(name, parts),
        Err(message) => Outcome::fail(name, message),
    }
}

mod replay {
    use chip::learning::{
        brian_decay_factor, EngineShape, LearningEngine, LearningProfile, LearningRandomness,
        PlasticSynapses, ProfileKind, RandomSite, SignMode, TraceKind, TraceParams, WeightFormat,
    };
    use chip::{AxonIdx, CompartmentIdx};
    use microcode::{parse_program, LearningLimits, Program};
    use serde_json::Value;

    type Result<T> = std::result::Result<T, String>;

    fn field<'a>(value: &'a Value, path: &str) -> Result<&'a Value> {
        let mut v = value;
        for key in path.split('.') {
            v = v.get(key).ok_or_else(|| format!("missing field `{path}`"))?;
        }
        Ok(v)
    }

    fn int(value: &Value, what: &str) -> Result<i64> {
        value.as_i64().ok_or_else(|| format!("`{what}` is not an integer"))
    }

    fn float(value: &Value, what: &str) -> Result<f64> {
        value.as_f64().ok_or_else(|| format!("`{what}` is not a number"))
    }

    fn list<'a>(value: &'a Value, what: &str) -> Result<&'a Vec<Value>> {
        value.as_array().ok_or_else(|| format!("`{what}` is not a list"))
    }

    fn ints(value: &Value, what: &str) -> Result<Vec<i64>> {
        list(value, what)?.iter().map(|v| int(v, what)).collect()
    }

    fn int_matrix(value: &Value, what: &str) -> Result<Vec<Vec<i64>>> {
        list(value, what)?.iter().map(|row| ints(row, what)).collect()
    }

    fn size(value: &Value, what: &str) -> Result<usize> {
        usize::try_from(int(value, what)?).map_err(|_| format!("`{what}` is negative"))
    }

    /// Compares a recorded nested array with what the replay produced.
    fn compare(what: &str, expected: &Value, got: &Value) -> Result<()> {
        fn walk(path: &mut String, expected: &Value, got: &Value) -> std::result::Result<(), String> {
            match (expected, got) {
                (Value::Array(e), Value::Array(g)) => {
                    if e.len() != g.len() {
                        return Err(format!("{path}: expected {} entries, got {}", e.len(), g.len()));
                    }
                    for (i, (e, g)) in e.iter().zip(g.iter()).enumerate() {
                        let len = path.len();
                        path.push_str(&format!("[{i}]"));
                        walk(path, e, g)?;
                        path.truncate(len);
                    }
                    Ok(())
                }
                (e, g) if e.as_i64().is_some() && e.as_i64() == g.as_i64() => Ok(()),
                (e, g) => Err(format!("{path}: expected {e}, got {g}")),
            }
        }
        walk(&mut what.to_owned(), expected, got)
    }

    fn rule_text<'a>(case: &'a Value, key: &str) -> Option<&'a str> {
        case.get("rule").and_then(|r| r.get(key)).and_then(Value::as_str)
    }

    /// The rules, compiled, and checked to print back to themselves.
    fn program(case: &Value) -> Result<Program> {
        let limits = LearningLimits::default();
        let program =
            Program::compile(rule_text(case, "dw"), rule_text(case, "dd"), rule_text(case, "dt"), &limits)
                .map_err(|e| format!("rule: {e}"))?;
        let reparsed =
            parse_program(&program.to_string(), &limits).map_err(|e| format!("rule: canonical text: {e}"))?;
        if reparsed != program {
            return Err(format!("rule: canonical text `{program}` parses to a different program"));
        }
        Ok(program)
    }

    fn trace_params(case: &Value) -> Result<Vec<(TraceKind, TraceParams, Option<f64>)>> {
        let mut out = Vec::new();
        let traces = field(case, "params.traces")?;
        let Some(map) = traces.as_object() else { return Err("`params.traces` is not an object".into()) };
        for (name, spec) in map {
            let kind =
                TraceKind::from_name(name).ok_or_else(|| format!("params.traces: unknown trace `{name}`"))?;
            let impulse = float(field(spec, "impulse")?, "impulse")?;
            let tau = u32::try_from(int(field(spec, "tau")?, "tau")?)
                .map_err(|_| format!("params.traces.{name}.tau is out of range"))?;
            let decay_factor = spec.get("decay_factor").and_then(Value::as_f64);
            out.push((kind, TraceParams { impulse, tau }, decay_factor));
        }
        Ok(out)
    }

    fn sign_mode(case: &Value) -> Result<SignMode> {
        let name = field(case, "params.weight.sign_mode")?.as_str().unwrap_or("");
        SignMode::from_name(name).ok_or_else(|| format!("params.weight.sign_mode: unknown `{name}`"))
    }

    pub(super) fn check(text: &str) -> Result<Vec<String>> {
        let case: Value = serde_json::from_str(text).map_err(|e| format!("not valid JSON: {e}"))?;
        let profile = field(&case, "profile")?.as_str().unwrap_or("");
        match ProfileKind::from_name(profile) {
            Some(ProfileKind::Brian2Loihi) => brian2loihi(&case),
            Some(ProfileKind::LavaBitApprox) => lava(&case),
            _ => Err(format!("profile: unknown profile `{profile}`")),
        }
    }

    /// Tells the engine of the pre and post spikes the case lists at step `t`.
    fn record_spikes(
        engine: &mut LearningEngine,
        pre_spikes: &[Vec<i64>],
        post_spikes: &[Vec<i64>],
        t: i64,
        rng: &mut dyn LearningRandomness,
    ) -> Result<()> {
        for (i, times) in pre_spikes.iter().enumerate() {
            if times.contains(&t) {
                engine.record_pre_spike(AxonIdx(i as u32), rng).map_err(|e| e.to_string())?;
            }
        }
        for (j, times) in post_spikes.iter().enumerate() {
            if times.contains(&t) {
                engine.record_post_spike(CompartmentIdx(j as u32), rng).map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    }

    fn brian2loihi(case: &Value) -> Result<Vec<String>> {
        let program = program(case)?;
        let mut profile = LearningProfile::new(ProfileKind::Brian2Loihi, program);
        profile.t_epoch = u8::try_from(int(field(case, "params.t_epoch")?, "t_epoch")?)
            .map_err(|_| "params.t_epoch is out of range")?;
        let traces = trace_params(case)?;
        for (kind, params, decay_factor) in &traces {
            let ours = brian_decay_factor(params.tau);
            if let Some(recorded) = decay_factor {
                if ours.to_bits() != recorded.to_bits() {
                    return Err(format!(
                        "params.traces.{}.decay_factor: expected {recorded:?}, got {ours:?}",
                        kind.name()
                    ));
                }
            }
            profile.traces.set(*kind, Some(*params));
        }
        let num_weight_bits =
            u8::try_from(int(field(case, "params.weight.num_weight_bits")?, "num_weight_bits")?)
                .map_err(|_| "params.weight.num_weight_bits is out of range")?;
        profile.weight = WeightFormat { sign_mode: sign_mode(case)?, num_weight_bits };
        let (lo, hi) = profile.weight_bounds();
        for (key, ours) in [
            ("precision", i64::from(profile.weight.precision())),
            ("min", i64::from(lo)),
            ("max", i64::from(hi)),
        ] {
            let recorded = int(field(case, &format!("params.weight.{key}"))?, key)?;
            if recorded != ours {
                return Err(format!("params.weight.{key}: expected {recorded}, got {ours}"));
            }
        }

        let CaseSizes { n_pre, n_post, n_steps } = case_sizes(case)?;
        let synapses = list(field(case, "synapses")?, "synapses")?;
        let mut pre_axon = Vec::new();
        let mut post_compartment = Vec::new();
        for s in synapses {
            pre_axon.push(AxonIdx(
                u32::try_from(size(field(s, "pre")?, "pre")?).map_err(|_| "synapse pre is out of range")?,
            ));
            post_compartment.push(CompartmentIdx(
                u32::try_from(size(field(s, "post")?, "post")?)
                    .map_err(|_| "synapse post is out of range")?,
            ));
        }
        let n_synapses = pre_axon.len();
        let mut weight_mant: Vec<i16> = ints(field(case, "w_init")?, "w_init")?
            .into_iter()
            .map(|w| i16::try_from(w).map_err(|_| format!("w_init value {w} is out of range")))
            .collect::<Result<_>>()?;
        let pre_spikes = int_matrix(field(case, "inputs.pre_spikes")?, "pre_spikes")?;
        let post_spikes = int_matrix(field(case, "inputs.post_spikes")?, "post_spikes")?;
        let weight_terms = int_matrix(field(case, "randomness.add_or_not")?, "add_or_not")?;
        let mut trace_bits: Vec<Option<Vec<Vec<i64>>>> = vec![None; TraceKind::ALL.len()];
        for (kind, _, _) in &traces {
            let key = format!("randomness.{}_add_or_not", kind.name());
            trace_bits[*kind as usize] = Some(int_matrix(field(case, &key)?, &key)?);
        }

        let shape = EngineShape { n_axons: n_pre, n_compartments: n_post, n_synapses, n_reward_channels: 0 };
        let mut engine = LearningEngine::new(profile, shape).map_err(|e| e.to_string())?;
        let mut record: Vec<(String, Vec<Vec<i64>>)> = Vec::new();
        let mut x0 = vec![vec![0i64; n_steps]; n_synapses];
        let mut y0 = x0.clone();
        let mut w_seen = x0.clone();
        let mut w_end = x0.clone();
        let mut seen: Vec<Vec<Vec<i64>>> = traces.iter().map(|_| x0.clone()).collect();
        let mut weights_per_epoch = Vec::new();
        let mut missing_draw: Option<String> = None;
        let mut delay: Vec<u8> = Vec::new();
        let mut tag: Vec<i16> = Vec::new();
        for t in 0..n_steps {
            let mut rng = |site: RandomSite, _fraction: f64| -> i32 {
                let recorded = match site {
                    RandomSite::TraceDecay { trace, owner } => {
                        trace_bits[trace as usize].as_ref().and_then(|m| m.get(owner)).and_then(|r| r.get(t))
                    }
                    RandomSite::Synaptic { synapse, .. } => weight_terms.get(synapse).and_then(|r| r.get(t)),
                    _ => None,
                };
                match recorded {
                    Some(&v) => v as i32,
                    None => {
                        missing_draw.get_or_insert_with(|| {
                            format!("randomness: no recorded value for {site:?} at t = {t}")
                        });
                        0
                    }
                }
            };
            record_spikes(&mut engine, &pre_spikes, &post_spikes, t as i64, &mut rng)?;
            for s in 0..n_synapses {
                w_seen[s][t] = i64::from(weight_mant[s]);
            }
            let mut view = PlasticSynapses {
                pre_axon: &pre_axon,
                post_compartment: &post_compartment,
                weight_mant: &mut weight_mant,
                delay: &mut delay,
                tag: &mut tag,
            };
            engine.end_step(&mut view, &mut rng).map_err(|e| e.to_string())?;
            let observed = engine.seen().ok_or("brian2loihi engine keeps no seen record")?;
            for s in 0..n_synapses {
                x0[s][t] = i64::from(observed.x0[s]);
                y0[s][t] = i64::from(observed.y0[s]);
                for (k, (kind, _, _)) in traces.iter().enumerate() {
                    seen[k][s][t] = i64::from(observed.trace(*kind, s));
                }
                w_end[s][t] = i64::from(weight_mant[s]);
            }
            let mut matrix = vec![vec![0i64; n_pre]; n_post];
            for s in 0..n_synapses {
                matrix[post_compartment[s].index()][pre_axon[s].index()] = i64::from(weight_mant[s]);
            }
            weights_per_epoch.push(serde_json::json!({ "t": t, "w": matrix }));
        }
        if let Some(message) = missing_draw {
            return Err(message);
        }
        record.push(("x0".into(), x0));
        record.push(("y0".into(), y0));
        for (k, (kind, _, _)) in traces.iter().enumerate() {
            record.push((format!("{}_seen", kind.name()), std::mem::take(&mut seen[k])));
        }
        record.push(("w_seen".into(), w_seen));
        record.push(("w_end".into(), w_end));
        let trajectory = field(case, "trajectory")?;
        let steps: Vec<i64> = (0..n_steps as i64).collect();
        compare("trajectory.t", field(trajectory, "t")?, &serde_json::json!(steps))?;
        for (key, values) in &record {
            compare(&format!("trajectory.{key}"), field(trajectory, key)?, &serde_json::json!(values))?;
        }
        compare_epochs(case, &weights_per_epoch)?;
        Ok(vec!["rule".into(), "params".into(), "trajectory".into(), "weights".into()])
    }

    fn compare_epochs(case: &Value, ours: &[Value]) -> Result<()> {
        let recorded = list(field(case, "weights_per_epoch")?, "weights_per_epoch")?;
        if recorded.len() != ours.len() {
            return Err(format!("weights_per_epoch: expected {} epochs, got {}", recorded.len(), ours.len()));
        }
        for (i, (e, g)) in recorded.iter().zip(ours.iter()).enumerate() {
            compare(&format!("weights_per_epoch[{i}].t"), field(e, "t")?, field(g, "t")?)?;
            compare(&format!("weights_per_epoch[{i}].w"), field(e, "w")?, field(g, "w")?)?;
        }
        Ok(())
    }

    /// Lava's 3F mode: the y-taus the learning engine decays post traces with.
    const LAVA_3F_Y_TAU: u32 = 65535;

    struct LavaEpoch {
        t_end: i64,
        x_trace_decay: f64,
        x_impulse: f64,
        y_trace_decay: f64,
        y_impulse: f64,
        syn_round: f64,
    }

    fn lava(case: &Value) -> Result<Vec<String>> {
        let program = program(case)?;
        let mut profile = LearningProfile::new(ProfileKind::LavaBitApprox, program);
        profile.t_epoch = u8::try_from(int(field(case, "params.t_epoch")?, "t_epoch")?)
            .map_err(|_| "params.t_epoch is out of range")?;
        let t_epoch = usize::from(profile.t_epoch);
        let three_factor = match field(case, "params.mode")?.as_str() {
            Some("2F") => false,
            Some("3F") => true,
            other => return Err(format!("params.mode: unknown mode {other:?}")),
        };
        for (kind, params, _) in trace_params(case)? {
            profile.traces.set(kind, Some(params));
        }
        if three_factor {
            for kind in TraceKind::POST {
                profile.traces.set(kind, Some(TraceParams { impulse: 0.0, tau: LAVA_3F_Y_TAU }));
            }
            profile.post_traces_external = true;
        }
        profile.weight = WeightFormat { sign_mode: sign_mode(case)?, num_weight_bits: 8 };
        let (lo, hi) = profile.weight_bounds();
        for (key, ours) in [("min", i64::from(lo)), ("max", i64::from(hi))] {
            let recorded = int(field(case, &format!("params.weight.{key}"))?, key)?;
            if recorded != ours {
                return Err(format!("params.weight.{key}: expected {recorded}, got {ours}"));
            }
        }

        let CaseSizes { n_pre, n_post, n_steps } = case_sizes(case)?;
        let w_init = int_matrix(field(case, "w_init")?, "w_init")?;
        let mut pre_axon = Vec::new();
        let mut post_compartment = Vec::new();
        let mut weight_mant = Vec::new();
        for (post, row) in w_init.iter().enumerate() {
            for (pre, &w) in row.iter().enumerate() {
                pre_axon.push(AxonIdx(pre as u32));
                post_compartment.push(CompartmentIdx(post as u32));
                weight_mant.push(i16::try_from(w).map_err(|_| format!("w_init value {w} is out of range"))?);
            }
        }
        let n_synapses = weight_mant.len();
        if w_init.len() != n_post || n_synapses != n_pre * n_post {
            return Err(format!("w_init: expected a {n_post}x{n_pre} matrix"));
        }
        let mut delay = vec![0u8; n_synapses];
        let mut tag = vec![0i16; n_synapses];
        let pre_spikes = int_matrix(field(case, "inputs.pre_spikes")?, "pre_spikes")?;
        let post_spikes = int_matrix(field(case, "inputs.post_spikes")?, "post_spikes")?;
        let y_inputs: Vec<(TraceKind, Vec<Vec<i64>>)> = if three_factor {
            TraceKind::POST
                .iter()
                .map(|&k| {
                    let key = format!("inputs.y_inputs.{}", k.name());
                    Ok((k, int_matrix(field(case, &key)?, &key)?))
                })
                .collect::<Result<_>>()?
        } else {
            Vec::new()
        };
        let per_step_y_impulse = ints(field(case, "randomness.per_step_y_impulse")?, "per_step_y_impulse")?;
        let epochs: Vec<LavaEpoch> = list(field(case, "randomness.epochs")?, "randomness.epochs")?
            .iter()
            .map(|e| {
                Ok(LavaEpoch {
                    t_end: int(field(e, "t_end")?, "t_end")?,
                    x_trace_decay: float(field(e, "x_trace_decay")?, "x_trace_decay")?,
                    x_impulse: float(field(e, "x_impulse")?, "x_impulse")?,
                    y_trace_decay: float(field(e, "y_trace_decay")?, "y_trace_decay")?,
                    y_impulse: float(field(e, "y_impulse")?, "y_impulse")?,
                    syn_round: float(field(e, "syn_round")?, "syn_round")?,
                })
            })
            .collect::<Result<_>>()?;

        let shape = EngineShape { n_axons: n_pre, n_compartments: n_post, n_synapses, n_reward_channels: 0 };
        let mut engine = LearningEngine::new(profile, shape).map_err(|e| e.to_string())?;
        engine.prepare_initial_weights(&mut weight_mant);
        let (mut weights, mut tag_1, mut tag_2) = (Vec::new(), Vec::new(), Vec::new());
        let mut pre_traces: Vec<Vec<Vec<i64>>> = vec![Vec::new(); 2];
        let mut post_traces: Vec<Vec<Vec<i64>>> = vec![Vec::new(); 3];
        let mut weights_per_epoch = Vec::new();
        let mut missing: Option<String> = None;
        let matrix =
            |values: &[i64]| -> Vec<Vec<i64>> { values.chunks(n_pre.max(1)).map(<[i64]>::to_vec).collect() };
        for t in 1..=n_steps {
            let epoch = if t % t_epoch == 0 { epochs.get(t / t_epoch - 1) } else { None };
            if let Some(e) = epoch {
                if e.t_end != t as i64 {
                    return Err(format!(
                        "randomness.epochs[{}].t_end: expected {t}, got {}",
                        t / t_epoch - 1,
                        e.t_end
                    ));
                }
            }
            let y_impulse_draw = per_step_y_impulse.get(t - 1).copied();
            let mut rng = |site: RandomSite, fraction: f64| -> i32 {
                // Lava compares 8-bit impulse fractions with integer draws, other fractions with doubles.
                let impulse_fraction = fraction * 256.0;
                let is_pre = |k: TraceKind| matches!(k, TraceKind::X1 | TraceKind::X2);
                let decision = match site {
                    RandomSite::RepeatedSpikeImpulse { trace, .. } if is_pre(trace) => {
                        Some(0.0 < impulse_fraction)
                    }
                    RandomSite::RepeatedSpikeImpulse { .. } => {
                        y_impulse_draw.map(|r| (r as f64) < impulse_fraction)
                    }
                    RandomSite::TraceDecay { trace, .. } => epoch
                        .map(|e| (if is_pre(trace) { e.x_trace_decay } else { e.y_trace_decay }) < fraction),
                    RandomSite::TraceImpulse { trace, .. } => epoch
                        .map(|e| (if is_pre(trace) { e.x_impulse } else { e.y_impulse }) < impulse_fraction),
                    RandomSite::Synaptic { .. } => epoch.map(|e| e.syn_round < fraction),
                };
                match decision {
                    Some(up) => i32::from(up),
                    None => {
                        missing.get_or_insert_with(|| {
                            format!("randomness: no recorded value for {site:?} at t = {t}")
                        });
                        0
                    }
                }
            };
            record_spikes(&mut engine, &pre_spikes, &post_spikes, t as i64, &mut rng)?;
            for (kind, values) in &y_inputs {
                for (j, row) in values.iter().enumerate() {
                    let v = row
                        .get(t - 1)
                        .copied()
                        .ok_or_else(|| format!("inputs.y_inputs.{}[{j}] is too short", kind.name()))?;
                    let v = u8::try_from(v).map_err(|_| {
                        format!("inputs.y_inputs.{}[{j}][{}] = {v} is out of range", kind.name(), t - 1)
                    })?;
                    engine.set_post_trace(CompartmentIdx(j as u32), *kind, v).map_err(|e| e.to_string())?;
                }
            }
            let mut view = PlasticSynapses {
                pre_axon: &pre_axon,
                post_compartment: &post_compartment,
                weight_mant: &mut weight_mant,
                delay: &mut delay,
                tag: &mut tag,
            };
            let learned = engine.end_step(&mut view, &mut rng).map_err(|e| e.to_string())?;
            let w: Vec<i64> = weight_mant.iter().map(|&w| i64::from(w)).collect();
            weights.push(matrix(&w));
            tag_1.push(matrix(&tag.iter().map(|&v| i64::from(v)).collect::<Vec<_>>()));
            tag_2.push(matrix(&delay.iter().map(|&v| i64::from(v)).collect::<Vec<_>>()));
            for (k, kind) in TraceKind::PRE.iter().enumerate() {
                pre_traces[k].push((0..n_pre).map(|i| i64::from(engine.trace(*kind, i))).collect());
            }
            for (k, kind) in TraceKind::POST.iter().enumerate() {
                post_traces[k].push((0..n_post).map(|j| i64::from(engine.trace(*kind, j))).collect());
            }
            if learned {
                weights_per_epoch.push(serde_json::json!({ "t": t, "w": matrix(&w) }));
            }
        }
        if let Some(message) = missing {
            return Err(message);
        }
        let trajectory = field(case, "trajectory")?;
        let steps: Vec<i64> = (1..=n_steps as i64).collect();
        compare("trajectory.t", field(trajectory, "t")?, &serde_json::json!(steps))?;
        compare("trajectory.weights", field(trajectory, "weights")?, &serde_json::json!(weights))?;
        compare("trajectory.tag_1", field(trajectory, "tag_1")?, &serde_json::json!(tag_1))?;
        compare("trajectory.tag_2", field(trajectory, "tag_2")?, &serde_json::json!(tag_2))?;
        for (k, kind) in TraceKind::PRE.iter().enumerate() {
            let key = kind.name();
            compare(
                &format!("trajectory.{key}"),
                field(trajectory, key)?,
                &serde_json::json!(pre_traces[k]),
            )?;
        }
        for (k, kind) in TraceKind::POST.iter().enumerate() {
            let key = kind.name();
            compare(
                &format!("trajectory.{key}"),
                field(trajectory, key)?,
                &serde_json::json!(post_traces[k]),
            )?;
        }
        compare_epochs(case, &weights_per_epoch)?;
        Ok(vec!["rule".into(), "params".into(), "trajectory".into(), "weights".into()])
    }

    /// Most steps, pre or post neurons (each) and recorded values (steps × synapses, per recorded
    /// variable) a learning case may declare: checked before anything is allocated from the sizes, so
    /// that an edited case is an error rather than an out-of-memory abort. The visible cases use at
    /// most a few hundred of each.
    const MAX_CASE_STEPS: usize = 1 << 24;
    const MAX_CASE_NEURONS: usize = 1 << 16;
    const MAX_CASE_RECORD_CELLS: usize = 1 << 26;

    struct CaseSizes {
        n_pre: usize,
        n_post: usize,
        n_steps: usize,
    }

    fn case_sizes(case: &Value) -> Result<CaseSizes> {
        let n_pre = size(field(case, "n_pre")?, "n_pre")?;
        let n_post = size(field(case, "n_post")?, "n_post")?;
        let n_steps = size(field(case, "n_steps")?, "n_steps")?;
        if n_steps > MAX_CASE_STEPS {
            return Err(format!(
                "n_steps = {n_steps} is over this checker's limit of {MAX_CASE_STEPS} steps"
            ));
        }
        for (key, n) in [("n_pre", n_pre), ("n_post", n_post)] {
            if n > MAX_CASE_NEURONS {
                return Err(format!(
                    "{key} = {n} is over this checker's limit of {MAX_CASE_NEURONS} neurons"
                ));
            }
        }
        let cells = (n_pre * n_post).max(1).saturating_mul(n_steps);
        if cells > MAX_CASE_RECORD_CELLS {
            return Err(format!(
                "n_pre × n_post × n_steps = {cells} recorded values is over this checker's limit of {MAX_CASE_RECORD_CELLS}"
            ));
        }
        Ok(CaseSizes { n_pre, n_post, n_steps })
    }
}

#[cfg(test)]
mod tests {
    /// Every shared case in the repository's learning folder passes.
    #[test]
    fn shared_learning_cases_pass() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/oracle/learning");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).expect("learning oracle folder") {
            let path = entry.expect("dir entry").path();
            if path.extension().is_some_and(|e| e == "json") {
                let name = path.file_stem().unwrap().to_string_lossy().into_owned();
                let outcome = super::check(&name, &std::fs::read_to_string(&path).unwrap());
                println!("{outcome}");
                assert!(matches!(outcome, crate::Outcome::Pass { .. }), "{outcome}");
                n += 1;
            }
        }
        assert!(n >= 4, "found {n} cases");
    }

    /// A single changed value anywhere in a trajectory is reported with its position.
    #[test]
    fn a_changed_value_fails_with_its_position() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/oracle/learning");
        for (file, array, post, index) in [
            ("b2l_01_pair_stdp_exc.json", "w_end", None, 60),
            ("lava_03_rstdp_tag_reward.json", "tag_1", Some(0), 40),
        ] {
            let text = std::fs::read_to_string(dir.join(file)).unwrap();
            let mut case: serde_json::Value = serde_json::from_str(&text).unwrap();
            let cell = match post {
                None => &mut case["trajectory"][array][0][index],
                Some(j) => &mut case["trajectory"][array][index][j][1],
            };
            *cell = serde_json::json!(cell.as_i64().unwrap() + 1);
            let outcome = super::check("mutated", &case.to_string());
            let crate::Outcome::Fail { message, .. } = outcome else {
                panic!("{file}: a mutated case passed")
            };
            assert!(
                message.contains(&format!("trajectory.{array}")) && message.contains(&format!("[{index}]")),
                "{message}"
            );
        }
    }
}

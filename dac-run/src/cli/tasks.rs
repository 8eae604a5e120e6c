//! `dac tasks`: the tasks a run can name, with their sizes.

/// `dac tasks`.
pub(super) fn tasks() {
    outln!("{:<26} {:>5} {:>7}  paper set", "task", "obs", "action");
    outln!("{:<26} {:>5} {:>7}  -", "pendulum (pure Rust)", 3, 1);
    for e in crate::registry::current().envs() {
        match (e.factory)(0) {
            Ok(env) => outln!(
                "{:<26} {:>5} {:>7}  (registered)",
                e.name,
                env.observation_spec().dim,
                env.action_spec().dim()
            ),
            Err(err) => outln!("{:<26} cannot be built: {err:#}", e.name),
        }
    }
    for t in dac_env::TASKS {
        outln!(
            "{:<26} {:>5} {:>7}  {}",
            t.name,
            t.obs_dim,
            t.action_dim,
            t.sets_label()
        );
    }
    outln!();
    for (alias, name) in dac_env::ALIASES {
        outln!("alias: {alias} = {name}");
    }
    outln!(
        "variants: TASK@key=value[,key=value], keys {} (e.g. cheetah-run@reward_scale=10, \
         cheetah-run@reward_noise=0.5)",
        dac_env::variants::VARIANT_KEYS.join(", ")
    );
    outln!("task sets for --tasks: all-dmc (Table 2), table3, dog");
}

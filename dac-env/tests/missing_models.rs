//! Without model files, building a task fails with a message that names the
//! fetch command. (Own test binary: it changes an environment variable.)

#[test]
fn missing_model_files_name_the_fetch_command() {
    let empty = std::env::temp_dir().join(format!("dac-env-no-models-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    // SAFETY: the only test in this binary; no other thread reads the environment.
    unsafe { std::env::set_var("DAC_DMC_MODELS", &empty) };
    let err = dac_env::make("cheetah-run", 0)
        .err()
        .expect("must fail")
        .to_string();
    assert!(err.contains("scripts/fetch-dmc-models.sh"), "{err}");
    assert!(err.contains("DAC_DMC_MODELS"), "{err}");
    for edited in ["quadruped-run", "dog-trot"] {
        let err = dac_env::make(edited, 0)
            .err()
            .expect("must fail")
            .to_string();
        assert!(err.contains("scripts/fetch-dmc-models.sh"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&empty);
}

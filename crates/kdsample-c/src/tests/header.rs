use std::path::Path;

/// The header cbindgen makes of this crate with `cbindgen.toml`.
fn generated() -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen reads the crate");
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("UTF-8")
}

#[test]
fn checked_in_header_is_what_cbindgen_makes_of_the_code() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("include/kdsample.h");
    let made = generated();
    if std::env::var_os("KDSAMPLE_BLESS").is_some() {
        std::fs::write(&path, &made).expect("write include/kdsample.h");
        return;
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        checked_in == made,
        "include/kdsample.h differs from what cbindgen makes of the code: rerun \
         `KDSAMPLE_BLESS=1 cargo test -p kdsample-c --lib header` and commit the header"
    );
}

#[test]
fn header_declares_every_exported_function() {
    let made = generated();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut names = Vec::new();
    for f in std::fs::read_dir(&dir).unwrap() {
        let text = std::fs::read_to_string(f.unwrap().path()).unwrap_or_default();
        for line in text.lines() {
            if let Some(rest) = line
                .trim_start()
                .strip_prefix("pub unsafe extern \"C\" fn ")
                .or_else(|| line.trim_start().strip_prefix("pub extern \"C\" fn "))
            {
                names.push(rest.split('(').next().unwrap().to_string());
            }
        }
    }
    assert!(names.len() >= 25, "found only {names:?}");
    for n in &names {
        assert!(made.contains(&format!("{n}(")), "{n} is not declared in the header");
    }
}

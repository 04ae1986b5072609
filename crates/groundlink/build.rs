//! Generates the Rust bindings of the project dialect (mavlink/ibvs_drone.xml) with
//! mavlink-bindgen, into OUT_DIR.

fn main() {
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let xml = std::path::Path::new("mavlink/ibvs_drone.xml");
    println!("cargo:rerun-if-changed={}", xml.display());
    // The generated code has optional derives behind features this crate does not offer.
    println!("cargo::rustc-check-cfg=cfg(feature, values(\"serde\", \"arbitrary\", \"ts-rs\"))");
    if let Err(e) = mavlink_bindgen::generate(mavlink_bindgen::XmlDefinitions::Files(vec![xml]), &out) {
        panic!("mavlink-bindgen failed on {}: {e}", xml.display());
    }
}

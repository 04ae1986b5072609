//! `air depth-dataset`: a depth network's training set rendered from the evaluation's arenas,
//! as NumPy files whose headers numpy reads (checked with numpy itself: images, depth and
//! the floor the calibration fits on), one CSV line per sample, and the recipe; bad options say what is wrong.

use tests::{TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

#[test]
fn a_small_set_is_written_as_numpy_arrays_with_its_recipe() {
    let tmp = TempDir::new("depth-dataset");
    let out = tmp.join("set");
    let o = out.to_str().unwrap();
    let (code, stdout, err) =
        run(AIR, &["depth-dataset", "--out", o, "--count", "12", "--per-arena", "4", "--families", "lab,camo"]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("wrote 12 samples from 3 arenas (lab 8, camo 4)"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    assert_eq!(csv.lines().count(), 13, "{csv}");
    assert!(csv.lines().nth(5).unwrap().contains(",camo,"), "{csv}");
    let recipe = std::fs::read_to_string(out.join("recipe.json")).unwrap();
    assert!(recipe.contains("\"families\": [\"lab\", \"camo\"]"), "{recipe}");
    // numpy reads the arrays: shapes, types, and depths that are metres in a room; the
    // floor's pixels are a good share of the views, and there 1 / depth is the floor's
    // inverse depth.
    let script = format!(
        "import numpy as np\nr = np.load('{o}/rgb.npy'); d = np.load('{o}/depth.npy'); f = np.load('{o}/floor.npy')\n\
         print(r.shape, r.dtype, d.shape, d.dtype, float(d.min()) > 0.1, float(d.max()) < 30.0, int(r.std() > 10))\n\
         m = f > 0\nprint(f.shape, f.dtype, float(m.mean()) > 0.1, float(np.abs(f[m] * d[m] - 1).max()) < 0.05)"
    );
    let (code, py, err) = run(tests::python().to_str().unwrap(), &["-c", &script]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        py.trim(),
        "(12, 256, 256, 3) uint8 (12, 128, 128) float32 True True 1\n(12, 128, 128) float32 True True",
        "{py}"
    );
    for (args, want) in [
        (vec!["--families", "plaid"], "unknown texture family `plaid`"),
        (vec!["--count", "0"], "at least 1"),
        (vec!["--size", "30"], "multiple of 4"),
    ] {
        let mut all = vec!["depth-dataset", "--out", o];
        all.extend(args.iter());
        let (code, _, err) = run(AIR, &all);
        assert_ne!(code, 0, "{args:?}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

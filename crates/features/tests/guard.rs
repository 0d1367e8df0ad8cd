//! `refuse_output_over_inputs`: same path, output inside input, input inside output, through
//! relative paths, `..`, symlinks and paths that do not exist yet.

use std::path::{Path, PathBuf};

use structmdc_features::{refuse_output_over_inputs, GuardError};

/// `path` (absolute) written relative to the current directory, through `..` up to `/`.
fn relative_from_cwd(path: &Path) -> PathBuf {
    let cwd = std::env::current_dir().unwrap().canonicalize().unwrap();
    let mut rel = PathBuf::new();
    for _ in cwd.components().skip(1) {
        rel.push("..");
    }
    rel.join(path.strip_prefix("/").unwrap())
}

fn setup() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().canonicalize().unwrap();
    std::fs::create_dir_all(root.join("data/void_150/data/seq/sparse_depth")).unwrap();
    std::fs::write(root.join("data/void_150/data/seq/sparse_depth/0.png"), b"x").unwrap();
    std::fs::create_dir_all(root.join("elsewhere")).unwrap();
    (dir, root)
}

#[test]
fn output_inside_input_is_refused_and_named() {
    let (_d, root) = setup();
    let input = root.join("data");
    let out = root.join("data/void_150/data");
    let e = refuse_output_over_inputs(&out, &[("data set root", &input)]).unwrap_err();
    assert!(matches!(e, GuardError::OutputInsideInput { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains(&out.display().to_string()) && msg.contains(&input.display().to_string()), "{msg}");
    assert!(msg.contains("lies inside the input data set root"), "{msg}");
}

#[test]
fn same_path_is_refused() {
    let (_d, root) = setup();
    let p = root.join("data");
    let e = refuse_output_over_inputs(&p, &[("image folder", &p)]).unwrap_err();
    assert!(matches!(e, GuardError::Same { .. }), "{e}");
    // A file output that is the input file.
    let f = root.join("data/void_150/data/seq/sparse_depth/0.png");
    assert!(matches!(refuse_output_over_inputs(&f, &[("image", &f)]), Err(GuardError::Same { .. })));
}

#[test]
fn input_inside_folder_output_is_refused() {
    let (_d, root) = setup();
    let e = refuse_output_over_inputs(&root, &[("image folder", &root.join("data/void_150"))]).unwrap_err();
    assert!(matches!(e, GuardError::InputInsideOutput { .. }), "{e}");
    assert!(e.to_string().contains("image folder"), "{e}");
}

#[test]
fn disjoint_paths_and_sibling_prefixes_pass() {
    let (_d, root) = setup();
    let input = root.join("data");
    refuse_output_over_inputs(&root.join("elsewhere/out"), &[("data set root", &input)]).unwrap();
    // `data2` starts with the characters of `data` but is not inside it.
    refuse_output_over_inputs(&root.join("data2"), &[("data set root", &input)]).unwrap();
    refuse_output_over_inputs(&root.join("elsewhere"), &[]).unwrap();
}

#[test]
fn relative_and_dotdot_paths_are_resolved() {
    let (_d, root) = setup();
    let input = relative_from_cwd(&root.join("data"));
    assert!(input.is_relative());
    // Goes out of `elsewhere` and back into `data` by `..`.
    let out = relative_from_cwd(&root.join("elsewhere/../data/void_150/data"));
    let e = refuse_output_over_inputs(&out, &[("data set root", &input)]).unwrap_err();
    assert!(matches!(e, GuardError::OutputInsideInput { .. }), "{e}");
    // `..` inside the part that does not exist yet.
    let out = root.join("elsewhere/new/../../data/new2");
    assert!(matches!(refuse_output_over_inputs(&out, &[("data set root", &root.join("data"))]), Err(GuardError::OutputInsideInput { .. })));
    refuse_output_over_inputs(&root.join("data/new/../../elsewhere/x"), &[("root", &root.join("data"))]).unwrap();
}

#[test]
fn nonexistent_output_inside_input_is_refused() {
    let (_d, root) = setup();
    let out = root.join("data/void_150/prepared/deeper/still");
    assert!(!out.exists());
    let e = refuse_output_over_inputs(&out, &[("data set root", &root.join("data"))]).unwrap_err();
    assert!(matches!(e, GuardError::OutputInsideInput { .. }), "{e}");
    // And a non-existent input inside the output (an input the job will create is still refused).
    let e = refuse_output_over_inputs(&root.join("elsewhere"), &[("list", &root.join("elsewhere/a/b.txt"))]);
    assert!(matches!(e, Err(GuardError::InputInsideOutput { .. })));
    assert!(!out.exists(), "the guard creates nothing");
}

#[cfg(unix)]
#[test]
fn symlinked_dirs_are_resolved() {
    let (_d, root) = setup();
    let link = root.join("elsewhere/link_to_void");
    std::os::unix::fs::symlink(root.join("data/void_150"), &link).unwrap();
    // Output through the link lands inside the real input.
    let e = refuse_output_over_inputs(&link.join("data"), &[("data set root", &root.join("data"))]).unwrap_err();
    assert!(matches!(e, GuardError::OutputInsideInput { .. }), "{e}");
    // Input given through the link, output the real folder.
    let e = refuse_output_over_inputs(&root.join("data/void_150"), &[("root", &link)]).unwrap_err();
    assert!(matches!(e, GuardError::Same { .. }), "{e}");
    // A symlinked output folder that points at the input.
    let out_link = root.join("out_link");
    std::os::unix::fs::symlink(root.join("data"), &out_link).unwrap();
    let e = refuse_output_over_inputs(&out_link, &[("root", &root.join("data"))]).unwrap_err();
    assert!(matches!(e, GuardError::Same { .. }), "{e}");
}

#[cfg(unix)]
#[test]
fn hard_linked_file_is_the_same_file() {
    let (_d, root) = setup();
    let a = root.join("data/void_150/data/seq/sparse_depth/0.png");
    let b = root.join("elsewhere/hard.png");
    std::fs::hard_link(&a, &b).unwrap();
    assert!(matches!(refuse_output_over_inputs(&b, &[("image", &a)]), Err(GuardError::Same { .. })));
}

#[test]
fn converts_into_features_error() {
    let (_d, root) = setup();
    let r: structmdc_features::Result<()> = refuse_output_over_inputs(&root, &[("root", &root)]).map_err(Into::into);
    assert!(r.unwrap_err().to_string().contains("is the input root"));
}

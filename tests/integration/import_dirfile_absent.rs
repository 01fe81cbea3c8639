//! Without the cargo feature `dirfile`, `open_dirfile` says how to get dirfile support.

use gyrostar::error::Error;
use gyrostar::import::open_dirfile;

#[test]
fn without_the_feature_open_dirfile_says_how_to_get_it() {
    let dir = crate::common::temp_dir();
    match open_dirfile(dir.path()) {
        Err(Error::Import { origin, reason }) => {
            assert_eq!(origin, format!("dirfile {}", dir.path().display()));
            assert!(reason.contains("libgetdata-dev"), "{reason}");
            assert!(reason.contains("--features dirfile"), "{reason}");
        }
        Err(other) => panic!("not an import error: {other}"),
        Ok(_) => panic!("a dirfile opened without dirfile support"),
    }
}

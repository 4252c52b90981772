//! The sim node's config: `[tf]` frame ids are checked and every bad one names its key.

use comanip_sim_node::{Config, Error};

#[test]
fn tf_frame_ids_are_tf2_ids_each_its_own() {
    let c = Config::from_toml_str("[tf]\nbase = \"world\"\nhand = \"operator_hand\"\n").expect("valid");
    assert_eq!(
        (c.tf.base.as_str(), c.tf.hand.as_str()),
        ("world", "operator_hand")
    );
    assert_eq!(c.tf.flange, "flange");
    for (text, key) in [
        ("[tf]\nbase = \"\"\n", "tf.base"),
        ("[tf]\ntool = \"/tip\"\n", "tf.tool"),
        ("[tf]\nhand = \"my hand\"\n", "tf.hand"),
        ("[tf]\nsensor = \"flange\"\n", "tf.sensor"),
    ] {
        match Config::from_toml_str(text) {
            Err(Error::Config { key: k, .. }) => assert_eq!(k, key, "{text}"),
            other => panic!("{text}: {other:?}"),
        }
    }
    assert!(matches!(
        Config::from_toml_str("[tf]\nchild = \"x\"\n"),
        Err(Error::Parse(_))
    ));
}

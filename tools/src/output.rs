//! The one place where a command's result is printed: as one JSON object with `--json`, or
//! as the text a person reads.

use crate::args::JsonArg;

/// Prints `value` as one JSON line with `--json`, else the text `text` makes of it.
pub fn print<T: serde::Serialize>(json: JsonArg, value: &T, text: impl FnOnce(&T) -> String) {
    if !self::json(json, value) {
        print!("{}", text(value));
    }
}

/// With `--json`, prints `value` as one JSON line and says so; without, prints nothing (the
/// caller prints its text).
pub fn json<T: serde::Serialize>(json: JsonArg, value: &T) -> bool {
    if json.json {
        println!(
            "{}",
            serde_json::to_string(value).expect("a result serialises")
        );
    }
    json.json
}

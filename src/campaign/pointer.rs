//! JSON Pointers (RFC 6901) into a request document: where a campaign axis puts its values.

use serde_json::Value;

/// The reference tokens of `pointer`, unescaped (`~1` is `/`, `~0` is `~`).
pub fn tokens(pointer: &str) -> Result<Vec<String>, String> {
    let Some(rest) = pointer.strip_prefix('/') else {
        return Err(format!(
            "{pointer:?} is not a JSON Pointer: it must start with '/' (e.g. /operating/shaft_speed_rpm)"
        ));
    };
    rest.split('/')
        .map(|token| {
            if token.replace("~0", "").replace("~1", "").contains('~') {
                return Err(format!("{token:?} in {pointer:?} has a '~' that is neither ~0 nor ~1"));
            }
            Ok(token.replace("~1", "/").replace("~0", "~"))
        })
        .collect()
}

/// Puts `value` at `pointer` in `doc`: replaces what is there, or adds the last member to an object
/// that exists. Every parent must exist.
pub fn set(doc: &mut Value, pointer: &str, value: Value) -> Result<(), String> {
    let tokens = tokens(pointer)?;
    let Some((last, parents)) = tokens.split_last() else {
        return Err("the pointer names the whole request; name a field in it".into());
    };
    let mut node = doc;
    let mut walked = String::new();
    for token in parents {
        walked.push('/');
        walked.push_str(token);
        node = match node {
            Value::Object(map) => map.get_mut(token),
            Value::Array(items) => token.parse::<usize>().ok().and_then(|i| items.get_mut(i)),
            _ => None,
        }
        .ok_or_else(|| {
            format!("the request has nothing at {walked} (the pointer must lead to a field of the request)")
        })?;
    }
    match node {
        Value::Object(map) => {
            map.insert(last.clone(), value);
            Ok(())
        }
        Value::Array(items) => {
            let slot = last.parse::<usize>().ok().and_then(|i| items.get_mut(i));
            let slot = slot.ok_or_else(|| format!("{walked} has no element {last}"))?;
            *slot = value;
            Ok(())
        }
        _ => Err(format!("{walked} is a value, not an object: nothing can be put under it")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn values_replace_fields_add_members_and_refuse_missing_parents() {
        let mut doc = json!({"operating": {"shaft_speed_rpm": 2100.0}, "output": {"channels": ["accel_x", "accel_y"]}});
        set(&mut doc, "/operating/shaft_speed_rpm", json!(1200)).unwrap();
        set(&mut doc, "/operating/radial_load_n", json!(5000)).unwrap();
        set(&mut doc, "/output/channels/1", json!("accel_x")).unwrap();
        assert_eq!(
            doc,
            json!({"operating": {"shaft_speed_rpm": 1200, "radial_load_n": 5000}, "output": {"channels": ["accel_x", "accel_x"]}})
        );
        assert!(set(&mut doc, "/fault/size/size_mm", json!(0.1)).unwrap_err().contains("nothing at /fault"));
        assert!(set(&mut doc, "operating", json!(1)).unwrap_err().contains("must start with '/'"));
        assert!(set(&mut doc, "/operating/shaft_speed_rpm/x", json!(1)).unwrap_err().contains("is a value"));
        let mut odd = json!({"a/b": {"~": 1}});
        set(&mut odd, "/a~1b/~0", json!(2)).unwrap();
        assert_eq!(odd, json!({"a/b": {"~": 2}}));
    }
}

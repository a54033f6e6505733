//! Dotted-key overrides of the configuration (`sim.vehicle.mass_kg = 1.6`),
//! the keys `autopilot config --print` shows: what the Python package and the
//! campaigns perturb.
//!
//! An override must name a key that exists and give a value of its type (an
//! integer where a float is expected is taken as that float); the result is
//! re-read with the configuration's own unknown-key checks and validated, so a
//! bad override is an error naming the key and never a half-changed
//! configuration.

use crate::config::{Config, ConfigError};
use toml::Value;

/// `cfg` with each `(dotted key, value)` applied in order, validated.
pub fn apply(cfg: &Config, overrides: &[(String, Value)]) -> Result<Config, ConfigError> {
    let mut root =
        Value::try_from(cfg).map_err(|e| ConfigError::Invalid(format!("configuration: {e}")))?;
    // Every override set, then one re-read: a campaign flight sets ten or more keys, and a
    // re-read per key cost more than a third of the flight. Only when that read fails are
    // they applied again one by one, so the error names the key that caused it.
    let mut all = root.clone();
    let set_all = overrides
        .iter()
        .try_for_each(|(key, value)| set(&mut all, key, value.clone()).map(drop));
    if set_all.is_ok() {
        if let Ok(text) = toml::to_string(&all) {
            if let Ok(out) = toml::from_str::<Config>(&text) {
                out.validate()?;
                return Ok(out);
            }
        }
    }
    let mut out = cfg.clone();
    for (key, value) in overrides {
        let added = set(&mut root, key, value.clone())?;
        // Re-read after each override, so an error names the key that caused it.
        let text = toml::to_string(&root).map_err(|e| ConfigError::Invalid(e.to_string()))?;
        out = toml::from_str(&text).map_err(|e: toml::de::Error| {
            let msg = e.message().trim();
            match &added {
                Some(known) if msg.contains("unknown field") => {
                    let part = key.rsplit('.').next().unwrap_or(key);
                    ConfigError::Invalid(format!(
                        "{key}: unknown key '{part}' (known here: {known})"
                    ))
                }
                _ => ConfigError::Invalid(format!("{key}: {msg}")),
            }
        })?;
    }
    out.validate()?;
    Ok(out)
}

/// Sets one dotted key inside `root`. A last part absent from its table (an
/// optional key such as `sim.faults.mocap_dropout_start_s`, which the printed
/// configuration omits while it is unset) is added as given; the re-read then
/// accepts it only if the configuration has that field. Returns the keys that
/// table had before, for that error, when the key was added.
fn set(root: &mut Value, key: &str, value: Value) -> Result<Option<String>, ConfigError> {
    let bad = |why: String| ConfigError::Invalid(format!("{key}: {why}"));
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(bad("not a dotted key (e.g. sim.vehicle.mass_kg)".into()));
    }
    let mut node = root;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        let table = node
            .as_table_mut()
            .ok_or_else(|| bad(format!("'{part}' is inside a value, not a table")))?;
        let known = table.keys().cloned().collect::<Vec<_>>().join(", ");
        let last = parts.peek().is_none();
        if last && !table.contains_key(part) {
            if matches!(value, Value::Float(f) if !f.is_finite()) {
                return Err(bad("must be a finite number".into()));
            }
            table.insert(part.to_string(), value);
            return Ok(Some(known));
        }
        let child = table
            .get_mut(part)
            .ok_or_else(|| bad(format!("unknown key '{part}' (known here: {known})")))?;
        if last {
            *child = coerce(child, value).map_err(bad)?;
            return Ok(None);
        }
        node = child;
    }
    Ok(None)
}

/// `new` in the type of `old`: integers become floats where a float is
/// expected; a table or an array replaces one of the same kind only.
fn coerce(old: &Value, new: Value) -> Result<Value, String> {
    match (old, new) {
        (Value::Float(_), Value::Integer(i)) => Ok(Value::Float(i as f64)),
        (Value::Float(_), Value::Float(f)) if !f.is_finite() => {
            Err(format!("must be a finite number (got {f})"))
        }
        (Value::Array(a), Value::Array(b)) => {
            let like = a.first();
            let items = b
                .into_iter()
                .map(|v| match like {
                    Some(l) => coerce(l, v),
                    None => Ok(v),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Value::Array(items))
        }
        (o, n) if std::mem::discriminant(o) == std::mem::discriminant(&n) => Ok(n),
        (o, n) => Err(format!(
            "expected {} (like {o}), got {} {n}",
            o.type_str(),
            n.type_str()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ov(k: &str, v: Value) -> Vec<(String, Value)> {
        vec![(k.to_string(), v)]
    }

    #[test]
    fn a_known_key_changes_only_that_value() {
        let base = Config::default();
        let m = base.sim.vehicle.mass_kg;
        let c = apply(&base, &ov("sim.vehicle.mass_kg", Value::Float(m * 1.1))).unwrap();
        assert_eq!(c.sim.vehicle.mass_kg, m * 1.1);
        let mut back = c.clone();
        back.sim.vehicle.mass_kg = m;
        assert_eq!(back, base);
    }

    #[test]
    fn integers_are_taken_as_floats_and_enums_by_name() {
        let c = apply(
            &Config::default(),
            &ov("sim.vehicle.mass_kg", Value::Integer(2)),
        )
        .unwrap();
        assert_eq!(c.sim.vehicle.mass_kg, 2.0);
        let c = apply(
            &Config::default(),
            &ov("autopilot.controller", Value::String("rgtc".into())),
        )
        .unwrap();
        assert_eq!(c.autopilot.controller.to_string(), "rgtc");
    }

    #[test]
    fn many_overrides_at_once_equal_one_by_one_and_a_bad_one_is_named() {
        let base = Config::default();
        let list = vec![
            ("sim.actual.true_mass_kg".to_string(), Value::Float(1.6)),
            (
                "sim.sensors.gyro_var_rad2ps2".to_string(),
                Value::Float(0.02),
            ),
            (
                "sim.faults.mocap_dropout_start_s".to_string(),
                Value::Integer(3),
            ),
            ("autopilot.lars.x.k1".to_string(), Value::Float(2.5)),
        ];
        let mut one_by_one = base.clone();
        for kv in &list {
            one_by_one = apply(&one_by_one, std::slice::from_ref(kv)).unwrap();
        }
        assert_eq!(apply(&base, &list).unwrap(), one_by_one);
        let mut bad = list.clone();
        bad.insert(
            2,
            ("sim.actual.true_mass_kg".to_string(), Value::Float(-1.0)),
        );
        let e = apply(&base, &bad).expect_err("negative mass").to_string();
        assert!(e.contains("true_mass_kg"), "{e}");
        let mut bad = list;
        bad.push((
            "sim.faults.mocap_dropout_start_s".to_string(),
            Value::Boolean(true),
        ));
        let e = apply(&base, &bad).expect_err("a bool start").to_string();
        assert!(e.starts_with("sim.faults.mocap_dropout_start_s"), "{e}");
    }

    #[test]
    fn an_optional_key_the_printed_configuration_omits_can_be_set() {
        let base = Config::default();
        assert_eq!(base.sim.faults.mocap_dropout_start_s, None);
        for v in [Value::Float(12.0), Value::Integer(12)] {
            let c = apply(&base, &ov("sim.faults.mocap_dropout_start_s", v)).unwrap();
            assert_eq!(c.sim.faults.mocap_dropout_start_s, Some(12.0));
        }
        for (v, says) in [
            (Value::String("soon".into()), "mocap_dropout_start_s"),
            (Value::Float(f64::INFINITY), "finite"),
            (Value::Float(-1.0), "mocap_dropout_start_s"),
        ] {
            let e = apply(&base, &ov("sim.faults.mocap_dropout_start_s", v))
                .expect_err("bad")
                .to_string();
            assert!(e.contains(says), "{e}");
        }
    }

    #[test]
    fn bad_overrides_name_the_key_and_change_nothing() {
        let base = Config::default();
        for (k, v, says) in [
            (
                "sim.vehicle.mas_kg",
                Value::Float(1.0),
                "unknown key 'mas_kg'",
            ),
            ("nope", Value::Float(1.0), "unknown key 'nope'"),
            ("sim..mass_kg", Value::Float(1.0), "not a dotted key"),
            (
                "sim.vehicle.mass_kg",
                Value::String("heavy".into()),
                "expected float",
            ),
            ("sim.vehicle.mass_kg.x", Value::Float(1.0), "inside a value"),
            ("sim.vehicle.mass_kg", Value::Float(f64::NAN), "finite"),
            (
                "autopilot.controller",
                Value::String("pid".into()),
                "controller",
            ),
        ] {
            let e = apply(&base, &ov(k, v)).expect_err(k).to_string();
            assert!(e.contains(says), "{k}: {e}");
            assert!(e.contains(k.split('.').next().unwrap_or(k)), "{k}: {e}");
        }
    }
}

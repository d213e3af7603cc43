//! Action-set documents read from JSON: relevance that cannot be
//! normalised is refused, the provenance is bounded, entries resolve in
//! time linear in the document, and reading text gives what reading the
//! parsed tree gives.

use std::time::{Duration, Instant};

use action_transfer::action_set::{ActionSet, ActionSetError, MAX_PROVENANCE_VALUES};
use action_transfer::gridworld::GridWorld;
use action_transfer::mdp::{Action, ActionSpace};
use serde_json::json;

#[test]
fn relevance_whose_sum_overflows_is_refused() {
    let space = GridWorld::default().action_space();
    let doc = json!({"actions": [{"index": 0, "relevance": 1e308}, {"index": 1, "relevance": 1e308}]});
    // Normalising by an infinite sum made every weight 0: a set that was
    // written and could not be read back.
    let e = ActionSet::from_json(&doc, &space).unwrap_err();
    assert!(matches!(e, ActionSetError::Relevance(_)), "{e:?}");
    assert!(
        e.to_string()
            .contains("the weights sum to more than the largest number"),
        "{e}"
    );
    let text = doc.to_string();
    assert_eq!(
        ActionSet::from_json_slice(text.as_bytes(), &space),
        Err(e.clone())
    );
    assert_eq!(ActionSet::new(vec![(0, 1e308), (1, 1e308)], space.len()), Err(e));
    // Large weights that sum to a number are normalised as before.
    let set = ActionSet::new(vec![(0, 1e307), (1, 3e307)], space.len()).unwrap();
    assert_eq!(set.relevance(), [0.25, 0.75]);
}

/// `{"actions": [...], "junk": [0, 0, ...]}` with `zeros` zeros: the
/// provenance holds `zeros + 1` values (the array and its items).
fn with_provenance(zeros: usize) -> serde_json::Value {
    json!({"actions": [{"index": 3, "relevance": 1.0}], "junk": vec![0; zeros]})
}

#[test]
fn the_provenance_holds_at_most_a_million_values() {
    let space = GridWorld::default().action_space();
    assert_eq!(MAX_PROVENANCE_VALUES, 1_000_000);
    let at_limit = with_provenance(999_999);
    let set = ActionSet::from_json(&at_limit, &space).unwrap();
    assert_eq!(set.provenance["junk"], at_limit["junk"]);
    let text = at_limit.to_string();
    assert_eq!(ActionSet::from_json_slice(text.as_bytes(), &space).unwrap(), set);
    // One more value: refused, from the tree and from the text (which names
    // where it stopped reading).
    let over = with_provenance(1_000_000);
    let e = ActionSet::from_json(&over, &space).unwrap_err();
    assert!(matches!(e, ActionSetError::Format(_)), "{e:?}");
    assert!(
        e.to_string().contains("holds more than 1000000 JSON values"),
        "{e}"
    );
    let e = ActionSet::from_json_slice(over.to_string().as_bytes(), &space).unwrap_err();
    assert!(
        e.to_string()
            .contains("holds more than 1000000 JSON values at line 1 column"),
        "{e}"
    );
    // Nested values count too.
    let nested = json!({"actions": [{"index": 3, "relevance": 1.0}], "a": {"b": vec![[0]; 500_000]}});
    assert!(ActionSet::from_json(&nested, &space).is_err());
}

#[test]
fn text_reads_as_the_parsed_document_reads() {
    let space = GridWorld::default().action_space();
    let mut set = ActionSet::new(vec![(3, 1.0), (45, 2.0), (163, 0.5)], space.len())
        .unwrap()
        .with_method("rtp");
    set.provenance.insert(
        "sources".into(),
        json!(["a.txt", {"seed": 1, "p": [0.5, null, true]}]),
    );
    let doc = set.to_json(&space);
    let text = serde_json::to_string_pretty(&doc).unwrap();
    let from_text = ActionSet::from_json_slice(text.as_bytes(), &space).unwrap();
    assert_eq!(from_text, set);
    assert_eq!(from_text, ActionSet::from_json(&doc, &space).unwrap());
    // Errors: JSON errors name the line and column; set errors are the
    // same from either form.
    let e = ActionSet::from_json_slice(b"{\n  \"actions\": [1,\n", &space).unwrap_err();
    assert!(
        matches!(e, ActionSetError::Format(_)) && e.to_string().contains("line 2"),
        "{e}"
    );
    let e = ActionSet::from_json_slice(b"[1]", &space).unwrap_err();
    assert!(matches!(e, ActionSetError::Format(_)), "{e}");
    let e = ActionSet::from_json_slice(b"{} x", &space).unwrap_err();
    assert!(e.to_string().contains("trailing characters"), "{e}");
    for doc in [
        json!({}),
        json!({"actions": [{"label": "X0.50", "relevance": 1.0}]}),
        json!({"actions": [{"label": "N0.50", "relevance": 1.0}, {"index": 0, "relevance": 1.0}]}),
        json!({"actions": []}),
        json!({"actions": [{"relevance": 1.0}]}),
        json!({"actions": [{"index": 0}]}),
        json!({"actions": [{"index": 0, "relevance": 1.0}], "size": "any"}),
        json!({"intervals": []}),
    ] {
        let text = doc.to_string();
        let (a, b) = (
            ActionSet::from_json(&doc, &space),
            ActionSet::from_json_slice(text.as_bytes(), &space),
        );
        assert_eq!(a.is_ok(), b.is_ok(), "{doc}");
        if let (Err(a), Err(b)) = (&a, &b) {
            assert_eq!(
                std::mem::discriminant(a),
                std::mem::discriminant(b),
                "{doc}: {a} / {b}"
            );
        }
    }
    // A repeated "actions" key is an error, not the last one silently.
    let e = ActionSet::from_json_slice(
        br#"{"actions": [{"index": 0, "relevance": 1}], "actions": [{"index": 1, "relevance": 1}]}"#,
        &space,
    )
    .unwrap_err();
    assert!(e.to_string().contains("duplicate field `actions`"), "{e}");
}

#[test]
fn entries_resolve_by_label_and_by_parameter_in_linear_time() {
    // 100,000 actions in 4 groups, found by label and by (group, p): a scan
    // of the space for every entry took about 20 s.
    let n = 100_000;
    let groups: Vec<String> = ["N", "S", "E", "W"].map(String::from).to_vec();
    let actions = (0..n)
        .map(|i| Action {
            label: format!("a{i}"),
            group: i % 4,
            param: Some((i / 4) as f64 / 1000.0),
        })
        .collect();
    let space = ActionSpace::new(groups, actions);
    let by_label: Vec<_> = (0..n)
        .rev()
        .map(|i| json!({"label": format!("a{i}"), "relevance": 1.0}))
        .collect();
    let by_param: Vec<_> = (0..n)
        .map(|i| {
            let direction = ["N", "S", "E", "W"][i % 4];
            json!({"direction": direction, "p": (i / 4) as f64 / 1000.0, "relevance": 1.0})
        })
        .collect();
    for entries in [by_label, by_param] {
        let doc = json!({ "actions": entries });
        let start = Instant::now();
        let set = ActionSet::from_json(&doc, &space).unwrap();
        assert!(start.elapsed() < Duration::from_secs(5), "{:?}", start.elapsed());
        assert_eq!(set.actions(), (0..n).collect::<Vec<_>>());
    }
}

#[test]
fn an_entry_by_parameter_finds_the_first_action_within_tolerance() {
    let action = |label: &str, group: usize, param: Option<f64>| Action {
        label: label.into(),
        group,
        param,
    };
    // Groups of the same name count as one; a parameter is matched within
    // 1e-9, to the first action in the space's order.
    let mut actions = vec![
        action("a", 1, Some(0.5)),
        action("b", 2, Some(0.5 + 5e-10)),
        action("c", 0, Some(0.5)),
        action("d", 0, Some(0.5 - 5e-10)),
        action("e", 0, None),
        action("f", 0, Some(0.7)),
    ];
    // Fillers, W at p = 1, 2, ...: found first, they make the entry after
    // them go through the index instead of a scan.
    actions.extend((0..8).map(|i| action(&format!("w{i}"), 3, Some(1.0 + i as f64))));
    let space = ActionSpace::new(vec!["N".into(), "S".into(), "N".into(), "W".into()], actions);
    let find = |d: &str, p: f64| {
        let entry = json!({"direction": d, "p": p, "relevance": 1.0});
        let scanned = ActionSet::from_json(&json!({ "actions": [entry] }), &space).map(|s| s.actions()[0]);
        let mut entries: Vec<_> = (0..8)
            .map(|i| json!({"direction": "W", "p": 1.0 + i as f64, "relevance": 1.0}))
            .collect();
        entries.push(entry);
        let indexed = ActionSet::from_json(&json!({ "actions": entries }), &space)
            .map(|s| s.actions().iter().copied().find(|&a| a < 6).unwrap());
        assert_eq!(scanned, indexed, "{d} {p}");
        scanned
    };
    assert_eq!(find("N", 0.5 + 4e-10), Ok(1));
    assert_eq!(find("N", 0.5 - 9e-10), Ok(2));
    assert_eq!(find("N", 0.5 - 1.2e-9), Ok(3));
    assert_eq!(find("S", 0.5), Ok(0));
    assert_eq!(find("N", 0.7), Ok(5));
    assert!(matches!(find("N", 0.6), Err(ActionSetError::UnknownAction(_))));
    assert!(matches!(find("W", 0.5), Err(ActionSetError::UnknownAction(_))));
    assert!(matches!(find("X", 0.5), Err(ActionSetError::UnknownAction(_))));
}

//! Programmatic MJCF edits (swimmer-swimmer6, quadruped-run) on an element
//! tree, as dm_control does them with lxml: element order is kept (it fixes
//! ids); whitespace and attribute order are not significant to MuJoCo.

use dac_core::env::EnvError;
use xmltree::{Element, XMLNode};

fn err(what: impl std::fmt::Display) -> EnvError {
    EnvError::Other(format!("editing the model XML: {what}"))
}

/// Parses MJCF text.
pub(crate) fn parse(xml: &str) -> Result<Element, EnvError> {
    Element::parse(xml.as_bytes()).map_err(err)
}

/// Serialises an element tree.
pub(crate) fn write(root: &Element) -> Result<String, EnvError> {
    let mut out = Vec::new();
    root.write(&mut out).map_err(err)?;
    String::from_utf8(out).map_err(err)
}

/// A new element with attributes.
pub(crate) fn element(tag: &str, attrs: &[(&str, &str)]) -> Element {
    let mut e = Element::new(tag);
    for (k, v) in attrs {
        e.attributes.insert((*k).to_string(), (*v).to_string());
    }
    e
}

fn is(e: &Element, tag: &str, name: &str) -> bool {
    e.name == tag && e.attributes.get("name").map(String::as_str) == Some(name)
}

/// The first element `<tag name="name">` in document order.
pub(crate) fn find_mut<'a>(
    root: &'a mut Element,
    tag: &str,
    name: &str,
) -> Option<&'a mut Element> {
    if is(root, tag, name) {
        return Some(root);
    }
    root.children
        .iter_mut()
        .filter_map(XMLNode::as_mut_element)
        .find_map(|c| find_mut(c, tag, name))
}

/// Removes the first `<tag name="name">` (with its subtree); errors if absent.
pub(crate) fn remove(root: &mut Element, tag: &str, name: &str) -> Result<(), EnvError> {
    fn go(e: &mut Element, tag: &str, name: &str) -> bool {
        if let Some(i) = e
            .children
            .iter()
            .position(|c| c.as_element().is_some_and(|c| is(c, tag, name)))
        {
            e.children.remove(i);
            return true;
        }
        e.children
            .iter_mut()
            .filter_map(XMLNode::as_mut_element)
            .any(|c| go(c, tag, name))
    }
    if go(root, tag, name) {
        Ok(())
    } else {
        Err(err(format!("no <{tag} name=\"{name}\"> to remove")))
    }
}

/// Removes every element named `tag`; returns how many were removed.
pub(crate) fn remove_all(root: &mut Element, tag: &str) -> usize {
    let before = root.children.len();
    root.children
        .retain(|c| c.as_element().is_none_or(|c| c.name != tag));
    let mut removed = before - root.children.len();
    for c in root.children.iter_mut().filter_map(XMLNode::as_mut_element) {
        removed += remove_all(c, tag);
    }
    removed
}

/// Sets attribute `key` of the first `<tag name="name">`; errors if absent.
pub(crate) fn set_attr(
    root: &mut Element,
    tag: &str,
    name: &str,
    key: &str,
    value: &str,
) -> Result<(), EnvError> {
    let e = find_mut(root, tag, name).ok_or_else(|| err(format!("no <{tag} name=\"{name}\">")))?;
    e.attributes.insert(key.to_string(), value.to_string());
    Ok(())
}

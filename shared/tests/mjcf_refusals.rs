//! The MJCF reader's refusals at the edge of each allowed range: a value just outside it is
//! refused with the file, the line and the range, the value on its inside edge is read. The
//! bad files far outside the ranges (and the elements outside the subset) are refused in
//! `tests/mechanism_files.rs`; these cases are the boundaries a comparison written the wrong
//! way round (`<` for `<=`, `z` for `|z|`) would move.

use funnelrt_shared::mjcf;

/// A one-link arm: a hinge with `axis`, an inertial with `mass` and `diaginertia`, its site at
/// `site`.
fn one_link(axis: &str, mass: &str, inertia: &str, site: &str) -> String {
    format!(
        "<mujoco model=\"edge\">\n\
         <worldbody>\n\
         <body name=\"link\">\n\
         <joint name=\"hinge\" axis=\"{axis}\"/>\n\
         <inertial pos=\"0.2 0 0\" mass=\"{mass}\" diaginertia=\"1e-9 0.02 {inertia}\"/>\n\
         <site name=\"tip\" pos=\"{site}\"/>\n\
         </body>\n\
         </worldbody>\n\
         <actuator><motor joint=\"hinge\"/></actuator>\n\
         </mujoco>\n"
    )
}

/// The message of the refusal of `text`, which names the file and the line of the element.
fn refusal(text: &str, line: u32) -> String {
    let e = mjcf::parse(text, "edge.xml")
        .err()
        .unwrap_or_else(|| panic!("accepted:\n{text}"));
    assert_eq!(e.line, line, "{e}");
    let said = e.to_string();
    assert!(said.starts_with("edge.xml:"), "{said}");
    said
}

#[test]
fn each_range_is_refused_just_outside_and_read_on_its_inside_edge() {
    let good = one_link("0 0 1", "0.5", "0.02", "0.4 0 0");
    mjcf::parse(&good, "edge.xml").unwrap();
    // A downward hinge axis is inside the plane's two directions.
    mjcf::parse(&one_link("0 0 -1", "0.5", "0.02", "0.4 0 0"), "edge.xml").unwrap();

    let zero_mass = refusal(&one_link("0 0 1", "0", "0.02", "0.4 0 0"), 5);
    assert!(
        zero_mass.contains("`mass`") && zero_mass.contains("> 0"),
        "{zero_mass}"
    );
    let zero_inertia = refusal(&one_link("0 0 1", "0.5", "0", "0.4 0 0"), 5);
    assert!(
        zero_inertia.contains("z inertia") && zero_inertia.contains("> 0"),
        "{zero_inertia}"
    );
    let below_plane = refusal(&one_link("0 0 1", "0.5", "0.02", "0.4 0 -0.1"), 6);
    assert!(below_plane.contains("z = -0.1"), "{below_plane}");
    let no_axis = refusal(&one_link("0 0 0", "0.5", "0.02", "0.4 0 0"), 4);
    assert!(
        no_axis.contains("`axis`") && no_axis.contains("zero"),
        "{no_axis}"
    );
}

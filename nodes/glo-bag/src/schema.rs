//! Full message definitions in rosbag2's `ros2msg` encoding, the schema of every MCAP channel.
//!
//! rosbag2 (`rosbag2_cpp::LocalMessageDefinitionSource::get_full_text`) stores the `.msg` text
//! of the topic's type, then, for each dependency, a newline, a line of 80 `=`, a line
//! `MSG: pkg/Name` and that type's `.msg` text, recursively: depth first, the dependencies of
//! each type in sorted order (a `std::set` of the field types as written, relative names
//! qualified with the package), each type once. This module does the same with the `.msg`
//! texts of the `glo-msgs` crate: the `glo_msgs` files (`glo_msgs::GLO_MSG_FILES`) and the ROS 2
//! standard types the suite uses (`glo_msgs::definitions`).

use anyhow::{bail, Result};

/// The `.msg` text of `pkg/Name` (or `pkg/msg/Name`), if this crate knows the type.
pub fn msg_text(type_name: &str) -> Option<&'static str> {
    let (pkg, name) = split(type_name)?;
    let std = match (pkg, name) {
        ("builtin_interfaces", "Time") => Some(glo_msgs::definitions::TIME_MSG),
        ("std_msgs", "Header") => Some(glo_msgs::definitions::HEADER_MSG),
        ("geometry_msgs", "Point") => Some(glo_msgs::definitions::POINT_MSG),
        ("geometry_msgs", "Quaternion") => Some(glo_msgs::definitions::QUATERNION_MSG),
        ("geometry_msgs", "Pose") => Some(glo_msgs::definitions::POSE_MSG),
        ("geometry_msgs", "PoseStamped") => Some(glo_msgs::definitions::POSE_STAMPED_MSG),
        ("geometry_msgs", "PoseArray") => Some(glo_msgs::definitions::POSE_ARRAY_MSG),
        ("rosgraph_msgs", "Clock") => Some(glo_msgs::definitions::CLOCK_MSG),
        _ => None,
    };
    std.or_else(|| {
        (pkg == "glo_msgs")
            .then(|| glo_msgs::GLO_MSG_FILES.iter().find(|(n, _)| *n == name))
            .flatten()
            .map(|(_, text)| *text)
    })
}

/// `(package, Name)` of `pkg/Name` or `pkg/msg/Name`.
fn split(type_name: &str) -> Option<(&str, &str)> {
    let parts: Vec<&str> = type_name.split('/').collect();
    match parts.as_slice() {
        [pkg, name] | [pkg, "msg", name] if !pkg.is_empty() && !name.is_empty() => {
            Some((pkg, name))
        }
        _ => None,
    }
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The non-primitive field types of a `.msg` text, as `pkg/Name`, sorted and deduplicated (the
/// `std::set` rosbag2 builds: a line's first word when whitespace follows it, array brackets
/// stripped, a name without a package taken from `package`).
pub fn dependencies(text: &str, package: &str) -> Vec<String> {
    let mut deps = std::collections::BTreeSet::new();
    for line in text.lines() {
        let line = line.trim_start();
        let end = line
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/'))
            .unwrap_or(line.len());
        let (ty, rest) = line.split_at(end);
        if ty.is_empty() {
            continue;
        }
        // Optional array brackets, then at least one whitespace character.
        let rest = match rest.strip_prefix('[') {
            Some(r) => match r.find(']') {
                Some(i) => &r[i + 1..],
                None => continue,
            },
            None => rest,
        };
        if !rest.starts_with(char::is_whitespace) || PRIMITIVES.contains(&ty) {
            continue;
        }
        deps.insert(if ty.contains('/') {
            ty.to_string()
        } else {
            format!("{package}/{ty}")
        });
    }
    deps.into_iter().collect()
}

/// The delimiter rosbag2 writes before a dependency's definition.
pub fn delimiter(dep: &str) -> String {
    format!("{}\nMSG: {dep}\n", "=".repeat(80))
}

/// The full `ros2msg` definition of `type_name` (`pkg/msg/Name`): its `.msg` text, then every
/// dependency as rosbag2 writes it. Fails naming the type whose definition is unknown.
pub fn full_definition(type_name: &str) -> Result<String> {
    fn append(
        ty: &str,
        seen: &mut std::collections::HashSet<String>,
        depth: u32,
        root: &str,
    ) -> Result<String> {
        if depth == 0 {
            bail!("the definition of {root} nests too deeply");
        }
        let Some(text) = msg_text(ty) else {
            bail!("no .msg definition is known for {ty} (needed by {root})");
        };
        let (pkg, _) = split(ty).expect("msg_text checked the name");
        let mut out = text.to_string();
        for dep in dependencies(text, pkg) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(&delimiter(&dep));
                out.push_str(&append(&dep, seen, depth - 1, root)?);
            }
        }
        Ok(out)
    }
    append(
        type_name,
        &mut std::collections::HashSet::new(),
        50,
        type_name,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_stamped_has_rosbag2s_full_definition() {
        // Written out by hand: the top-level text, then Pose (with Point and Quaternion, depth
        // first), then Header (with Time), each after a newline, 80 '=' and `MSG: pkg/Name`.
        let eq = "================================================================================";
        let expected = format!(
            "# A pose with a reference frame and a timestamp.\n\
             \n\
             std_msgs/Header header\n\
             Pose pose\n\
             \n\
             {eq}\n\
             MSG: geometry_msgs/Pose\n\
             # A pose in free space: position and orientation.\n\
             \n\
             Point position\n\
             Quaternion orientation\n\
             \n\
             {eq}\n\
             MSG: geometry_msgs/Point\n\
             # A position in free space.\n\
             float64 x\n\
             float64 y\n\
             float64 z\n\
             \n\
             {eq}\n\
             MSG: geometry_msgs/Quaternion\n\
             # An orientation in free space as a quaternion.\n\
             \n\
             float64 x 0\n\
             float64 y 0\n\
             float64 z 0\n\
             float64 w 1\n\
             \n\
             {eq}\n\
             MSG: std_msgs/Header\n\
             # Standard metadata of stamped data: when, and in which coordinate frame.\n\
             \n\
             # Seconds and nanoseconds.\n\
             builtin_interfaces/Time stamp\n\
             \n\
             # The frame this data is associated with.\n\
             string frame_id\n\
             \n\
             {eq}\n\
             MSG: builtin_interfaces/Time\n\
             # Time since the epoch (ROS time): seconds and nanoseconds.\n\
             \n\
             # Seconds, any int32.\n\
             int32 sec\n\
             \n\
             # Nanoseconds in [0, 1e9), added to the seconds.\n\
             uint32 nanosec\n"
        );
        assert_eq!(eq.len(), 80);
        assert_eq!(
            full_definition("geometry_msgs/msg/PoseStamped").unwrap(),
            expected
        );
    }

    #[test]
    fn dependencies_are_sorted_qualified_and_unique() {
        let text = glo_msgs::GLO_MSG_FILES
            .iter()
            .find(|(n, _)| *n == "AssociatedEds")
            .unwrap()
            .1;
        assert_eq!(
            dependencies(text, "glo_msgs"),
            ["geometry_msgs/Point", "std_msgs/Header"]
        );
        assert_eq!(
            dependencies(
                "Foo[3] a\nbar_msgs/Baz[] b\n# Qux q\nFoo c\nuint8 X=1\n",
                "p"
            ),
            ["bar_msgs/Baz", "p/Foo"]
        );
    }

    #[test]
    fn each_dependency_appears_once() {
        // Header reaches Time; AssociatedEds needs Point and Header: each once, Time after Header.
        let d = full_definition("glo_msgs/msg/AssociatedEds").unwrap();
        let sections: Vec<&str> = d.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
        assert_eq!(
            sections,
            [
                "geometry_msgs/Point",
                "std_msgs/Header",
                "builtin_interfaces/Time"
            ]
        );
    }

    #[test]
    fn unknown_types_are_named() {
        let e = full_definition("sensor_msgs/msg/Imu")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sensor_msgs/msg/Imu"), "{e}");
        assert!(full_definition("nonsense").is_err());
    }
}

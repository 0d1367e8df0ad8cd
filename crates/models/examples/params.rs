//! Prints the trainable parameter counts per module of the four variants as JSON.
//! `cargo run --release -p structmdc-models --example params`
fn main() -> Result<(), structmdc_models::ModelError> {
    let table = structmdc_models::parameter_table()?;
    println!("{}", serde_json::to_string_pretty(&table).expect("serialisable report"));
    Ok(())
}

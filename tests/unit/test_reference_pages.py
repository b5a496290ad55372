"""The generated reference pages match the code they are generated from."""

from amprl import reference
from amprl.config import Config


def test_the_configuration_page_is_current():
    assert reference.main(["--check"]) == 0, "docs/configuration.md is stale: python -m amprl.reference"


def test_the_configuration_page_lists_every_key_with_its_default_and_goes_stale_when_a_description_changes(monkeypatch):
    page = reference.configuration_page()
    for section, f in Config.model_fields.items():
        if section == "config_version":  # (a stamp of saved configs, not a setting)
            continue
        for key in f.annotation.model_fields:
            assert f"| `{section}.{key}` |" in page, f"{section}.{key}"
    assert "| `train.precision` | `auto` \\| `fp32` \\| `bf16` | `auto` | yes |" in page
    field = Config.model_fields["train"].annotation.model_fields["precision"]
    monkeypatch.setattr(field, "description", field.description + " (changed)")
    assert reference.main(["--check"]) == 1

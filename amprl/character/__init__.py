"""Characters: our MJCF models and their description (DoF layout, key and contact bodies)."""

from amprl.character.character import HUMANOID, Character, CharacterSpec, JointGroup, load_character

__all__ = ["HUMANOID", "Character", "CharacterSpec", "JointGroup", "load_character"]

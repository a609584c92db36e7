"""Test configuration: the tests run against the checkout (installed or not)."""
